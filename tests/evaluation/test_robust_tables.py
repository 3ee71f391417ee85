"""Selectors judged under model mismatch (safeinit.evaluation.robust_tables): the rollouts'
choices, the Monte Carlo rollout as the top of the gap, McNemar against nominal rollout, the grid
table's pooling and ratios, the combined tables' order."""

import numpy as np
import pandas as pd
import pytest

from safeinit.evaluation.robust_tables import (GRID_COLUMNS, ROW_COLUMNS, combine_scores,
                                               grid_rows, grid_table, most_successful_choice,
                                               robust_choices, robust_time_rows)
from safeinit.evaluation.selector_tables import selector_rows


def test_the_most_successful_candidate_breaks_ties_by_violations_then_index():
    successes = np.array([[1, 3, 3, 0], [0, 0, 0, 0], [2, 2, 2, 2]])
    violations = np.array([[0.0, 0.5, 0.25, 0.0], [1.0, 0.5, 0.5, 2.0], [0.0, 0.0, 0.0, 0.0]])
    assert most_successful_choice(successes, violations).tolist() == [2, 1, 0]
    with pytest.raises(ValueError, match="alike"):
        most_successful_choice(successes, violations[:, :2])


def cell():
    """Two runs of three candidates: the nominal model likes candidate 0, the scoring draw
    rewards candidate 2, the Monte Carlo draws know it."""
    return {"random_choice": np.array([1, 1]),
            "nominal_success": np.array([[True, False, True], [True, True, False]]),
            "nominal_violations": np.array([[0, 1, 0], [0, 0, 2]]),
            "mc_successes": np.array([[1, 0, 6], [0, 2, 7]]),
            "mc_violations": np.array([[1.0, 2.0, 0.2], [2.0, 1.0, 0.1]]),
            "success": np.array([[False, False, True], [False, False, True]]),
            "violations": np.array([[1, 2, 0], [3, 1, 0]])}


def test_the_rollouts_choose_from_what_they_see_and_are_judged_on_the_scoring_draw():
    c = cell()
    scores = {"set_net": np.array([[0.1, 0.2, 0.9], [0.9, 0.8, 0.1]])}
    choices = robust_choices(c, scores, 6, "set_net", [2])
    assert choices["nominal_rollout"].tolist() == [0, 0]
    assert choices["mc_rollout_6"].tolist() == [2, 2]
    assert choices["set_net"].tolist() == [2, 0]
    # hybrid_2: set_net's top two, rolled out in the nominal model
    assert choices["hybrid_2"].tolist() == [2, 0]
    rows = {r["selector"]: r for r in selector_rows("v6_r4", 3, 0, c, choices, 0.95,
                                                    reference="nominal_rollout",
                                                    gap_top="mc_rollout_6")}
    assert rows["mc_rollout_6"]["p_s"] == 100.0 and rows["mc_rollout_6"]["gap_closed"] == 1.0
    assert rows["nominal_rollout"]["p_s"] == 0.0
    assert rows["set_net"]["p_s"] == 50.0
    assert rows["set_net"]["top_p_s"] == 100.0
    expected = 100.0 * c["success"].mean()
    assert rows["set_net"]["gap_closed"] == pytest.approx((50.0 - expected) / (100.0 - expected))
    # McNemar against nominal rollout: set_net wins run 0, no run the other way
    assert (rows["set_net"]["mcnemar_b"], rows["set_net"]["mcnemar_c"]) == (1, 0)
    assert list(rows["set_net"])[:2] == ["setting", "selector"]


def test_rollout_times_scale_with_the_draws_and_hybrid_adds_its_base():
    rows = {r["selector"]: r for r in robust_time_rows(
        {"level": "low"}, {"set_net": 0.01}, (10, 4), 0.002, 0.003, 8, "set_net", [2])}
    assert rows["nominal_rollout"]["online_time_s"] == pytest.approx(10 * 4 * 0.002)
    assert rows["mc_rollout_8"]["online_time_s"] == pytest.approx(10 * 4 * 8 * 0.003)
    assert rows["hybrid_2"]["online_time_s"] == pytest.approx(0.01 + 10 * 2 * 0.002)
    assert rows["random"]["online_time_s"] == 0.0


def grid_cell(scale):
    return {"success": np.array([[True, False], [True, True]]),
            "violations": np.array([[0, 2], [0, 0]]) * scale, "timeout": np.zeros((2, 2), bool),
            "arrived": np.full((2, 2), 3), "arrival_time_sum": np.full((2, 2), 30.0),
            "robust_success": np.array([[True, True], [True, True]]),
            "robust_violations": np.array([[0, 1], [0, 0]]) * scale,
            "robust_timeout": np.zeros((2, 2), bool),
            "robust_arrived": np.full((2, 2), 3), "robust_arrival_time_sum": np.full((2, 2), 33.0)}


def test_the_grid_table_pools_per_n_and_overall_with_ratios_to_the_nominal_grid():
    rows = []
    for n, scale in ((3, 1), (4, 2)):
        rows += grid_rows({"level": "medium", "setting": "v6_r4", "n_vehicles": n, "n_fixed": 0},
                          grid_cell(scale))
    table = grid_table(rows)
    pooled = table[(table["n_vehicles"] == "all")].set_index("grid")
    assert pooled.loc["nominal", "violations_per_run"] == pytest.approx(6 / 8)
    assert pooled.loc["robust", "violations_ratio"] == pytest.approx(0.5)
    assert pooled.loc["robust", "arrival_time_ratio"] == pytest.approx(1.1)
    assert pooled.loc["robust", "p_s"] == 100.0
    assert set(table["n_vehicles"]) == {"3", "4", "all"}


def test_combined_tables_keep_the_level_order_and_the_columns_of_the_rows():
    def record(level, p):
        row = {c: 0 for c in ROW_COLUMNS}
        row.update(level=level, setting="v6_r4", selector="random", n_vehicles="3", n_fixed="0",
                   n_runs=10, n_success=p, p_s=10.0 * p, gap_closed=float("nan"))
        grid = {c: 1 for c in GRID_COLUMNS}
        grid.update(level=level, setting="v6_r4", n_vehicles=3, grid="nominal")
        time = {"level": level, "setting": "v6_r4", "n_vehicles": 3, "n_fixed": 0,
                "selector": "random", "online_time_s": 0.0, "how": "none"}
        # JSON sorts a record's keys: the tables must not
        return {"rows": [dict(sorted(row.items()))], "times": [time], "grids": [grid]}

    table, timing, grid = combine_scores([record("high", 3), record("none", 9)],
                                         ["none", "high"], 0.95)
    assert list(table.columns[:3]) == ["level", "setting", "selector"]
    assert table["level"].tolist() == ["none", "high", "none", "high"]
    assert table[table["n_vehicles"] == "all"]["p_s"].tolist() == [90.0, 30.0]
    assert timing["level"].tolist() == ["none", "high"]
    with pytest.raises(ValueError, match="not in robust.levels"):
        combine_scores([record("low", 1)], ["none"], 0.95)
    assert isinstance(grid, pd.DataFrame)
