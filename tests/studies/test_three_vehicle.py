"""The three-vehicle check (safeinit.studies.three_vehicle): draws, eligibility, exact bound, table rows."""

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from scipy.stats import binom

from safeinit.sim.scenarios import ScenarioParams, nominal_starts
from safeinit.sim.simulator import SimulationParams
from safeinit.core.specs import SimulationSpec, ThreeVehicleCheckSpec
from safeinit.core.mismatch import Disturbance, level_disturbance
from safeinit.studies.three_vehicle import (COLUMNS, check_levels, check_setting,
                                            clopper_pearson_upper, draw_hard_runs,
                                            initial_min_value, passing_variants)

BASE = {
    "settings": {"v6_r4": {"speed": 6.0, "danger_radius": 4.0}},
    "vehicle": {"max_turn_rate": 1.0, "goal_radius": 1.0, "heading_gain": 5.0},
    "simulation": {"dt": 0.1, "t_max": 40.0, "threads": 1},
    "safety": {"controller": "assignment", "threshold": [1.5], "objective_order": "keep_first",
               "prefer_positive_avoider": False},
}


def test_hard_runs_are_per_run_and_stay_in_the_jittered_box():
    params = ScenarioParams()
    states, goals = draw_hard_runs(5, "v6_r4", 200, params)
    again, _ = draw_hard_runs(5, "v6_r4", 50, params)
    np.testing.assert_array_equal(states[:50], again)  # run r does not depend on the run count
    other, _ = draw_hard_runs(6, "v6_r4", 50, params)
    assert not np.allclose(other, again)
    nominal = nominal_starts(3)
    offset = states - nominal
    assert np.abs(offset[..., :2]).max() <= 4.0 and np.abs(offset[..., :2]).max() > 3.0
    heading = (offset[..., 2] + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(heading).max() <= np.pi / 10 + np.pi / 5 + 1e-12
    np.testing.assert_allclose(goals, np.broadcast_to(-nominal[:, :2], goals.shape))


@pytest.mark.parametrize("k, n", [(0, 10), (0, 10000), (3, 50), (7, 7), (12, 4000)])
def test_clopper_pearson_upper_bound_is_exact(k, n):
    upper = clopper_pearson_upper(k, n, 0.95)
    if k == n:
        assert upper == 1.0
        return
    assert binom.cdf(k, n, upper) == pytest.approx(0.05, rel=1e-6)
    if k == 0:
        assert upper == pytest.approx(1 - 0.05 ** (1 / n), rel=1e-9)
    with pytest.raises(ValueError):
        clopper_pearson_upper(n + 1, n, 0.95)


def test_variant_overrides_safety_and_dt_only():
    base = SimulationSpec.from_config(BASE, "v6_r4")
    merged = base.with_variant({"safety": {"threshold": [3.0, 1.5]}, "simulation": {"dt": 0.05},
                                "description": "x"})
    assert merged.thresholds == (1.5, 3.0) and merged.dt == 0.05
    assert merged.objective_order == "keep_first" and merged.t_max == base.t_max
    assert base.dt == 0.1  # the base is not changed
    assert SimulationParams.from_spec(base.with_variant({"safety": {"prefer_positive_avoider": True}})) \
        .prefer_positive_avoider is True


def test_check_rows_count_eligible_runs_and_violations(small_value_grid):
    check = ThreeVehicleCheckSpec(runs=400, start_value_above=1.5, confidence=0.95, variants={
        "default": {}, "goal_only": {"safety": {"controller": "goal_only"}}})
    rows = check_setting("v6_r4", small_value_grid, SimulationSpec.from_config(BASE, "v6_r4"),
                         check, 5, ScenarioParams())
    table = pd.DataFrame(rows, columns=list(COLUMNS))
    assert list(table["variant"]) == ["default", "goal_only"]
    states, _ = draw_hard_runs(5, "v6_r4", 400, ScenarioParams())
    min_value = initial_min_value(small_value_grid, states)
    assert (table["eligible"] == int((min_value > 1.5).sum())).all()
    assert (table["unsafe_start"] == int((min_value <= 0).sum())).all()
    assert 0.15 * 400 < table["unsafe_start"].iloc[0] < 0.45 * 400
    default, goal_only = table.iloc[0], table.iloc[1]
    assert goal_only["violating_runs"] > 5 * max(default["violating_runs"], 1)
    assert default["violations"] >= default["violating_runs"]
    assert default["violation_rate_upper"] > default["violation_rate"]
    assert 2.0 < default["mean_arrival_time_s"] <= default["mean_completion_time_s"] < 40.0
    assert goal_only["successes"] < default["successes"]
    assert passing_variants(table, max_violating_runs=10 ** 6) == ["default", "goal_only"]
    assert passing_variants(table, max_violating_runs=int(default["violating_runs"])) == \
        ["default"]


def test_the_check_per_level_and_grid_is_the_check_of_each_world(small_value_grid):
    check = ThreeVehicleCheckSpec(runs=300, start_value_above=1.5, confidence=0.95,
                                  variants={"configured": {}})
    base = SimulationSpec.from_config(BASE, "v6_r4")
    high = Disturbance(**level_disturbance("high", 1.0))
    worlds = {"none": base, "high": replace(base, disturbance=high)}
    rows = check_levels("v6_r4", {"nominal": small_value_grid, "robust": small_value_grid}, worlds,
                        check, 5, ScenarioParams())
    assert [(r["level"], r["grid"]) for r in rows] == [("none", "nominal"), ("high", "nominal"),
                                                       ("none", "robust"), ("high", "robust")]
    plain = check_setting("v6_r4", small_value_grid, base, check, 5, ScenarioParams())[0]
    assert {k: rows[0][k] for k in plain} == plain  # the nominal world is the plain check
    assert rows[1]["eligible"] == plain["eligible"]  # eligibility by the grid, not the world
    # "high" breaks the nominal controller clearly
    assert rows[1]["violating_runs"] > plain["violating_runs"] + 5
