"""Robust cells (safeinit.evaluation.robust_cells): the nominal cell's runs simulated again in a
disturbed world, a scoring draw the Monte Carlo draws never see, paired candidates, the file."""

import numpy as np
import pytest

from safeinit.core.io import DataFileError
from safeinit.core.mismatch import Disturbance, level_disturbance
from safeinit.core.seeding import STAGE_EVALUATION, disturbance_seeds
from safeinit.evaluation.cells import Cell
from safeinit.evaluation.robust_cells import (NOMINAL_ARRAYS, ROBUST_ARRAYS, read_robust_cell,
                                              simulate_robust_cell, write_robust_cell)
from safeinit.sim.scenarios import ScenarioParams
from safeinit.sim.simulator import SimulationParams

NOMINAL = SimulationParams(speed=6.0, danger_radius=4.0)
RUNS, CANDIDATES, N = 6, 4, 4


def nominal_runs(grid, n_fixed=0):
    """The nominal cell's arrays as rule evaluate_cells stores them."""
    cell = Cell("v6_r4", N, n_fixed, 5, ScenarioParams(), grid, NOMINAL)
    _, goals, candidates, fixed, random_choice = cell.draw(RUNS, CANDIDATES)
    result = cell.simulate_candidates(goals, candidates)
    return {"candidates": candidates, "goals": goals, "fixed_mask": fixed,
            "random_choice": random_choice,
            "success": result.success.reshape(RUNS, CANDIDATES),
            "violations": result.violations.reshape(RUNS, CANDIDATES)}


def world(level):
    return NOMINAL.replace(disturbance=Disturbance(**level_disturbance(level, 1.0)))


def test_the_seeds_of_further_draws_are_new_and_draw_zero_is_the_scoring_seed():
    runs = np.arange(5)
    scoring = disturbance_seeds(5, STAGE_EVALUATION, "v6_r4", N, runs)
    assert np.array_equal(scoring, disturbance_seeds(5, STAGE_EVALUATION, "v6_r4", N, runs, 0))
    draws = [disturbance_seeds(5, STAGE_EVALUATION, "v6_r4", N, runs, d) for d in (1, 2)]
    seen = set(scoring.tolist())
    for seeds in draws:
        assert not seen & set(seeds.tolist())
        seen |= set(seeds.tolist())
    with pytest.raises(ValueError, match="draw"):
        disturbance_seeds(5, STAGE_EVALUATION, "v6_r4", N, runs, -1)


def test_in_the_nominal_world_every_draw_is_the_nominal_cell(small_value_grid):
    nominal = nominal_runs(small_value_grid)
    cell = Cell("v6_r4", N, 0, 5, ScenarioParams(), small_value_grid, NOMINAL)
    arrays = simulate_robust_cell(cell, nominal, small_value_grid, mc_draws=3)
    assert set(arrays) == set(ROBUST_ARRAYS)
    assert np.array_equal(arrays["success"], nominal["success"])
    assert np.array_equal(arrays["nominal_success"], nominal["success"])
    assert np.array_equal(arrays["mc_successes"], 3 * nominal["success"].astype(int))
    # the same grid as "robust": the robust columns are the scoring draw's
    for key in ("success", "violations", "timeout", "arrived", "arrival_time_sum"):
        assert np.array_equal(arrays[f"robust_{key}"], arrays[key])


def test_a_disturbed_cell_keeps_the_runs_and_scores_on_a_draw_the_monte_carlo_never_sees(
        small_value_grid):
    nominal = nominal_runs(small_value_grid, n_fixed=1)
    cell = Cell("v6_r4", N, 1, 5, ScenarioParams(), small_value_grid, world("high"))
    arrays = simulate_robust_cell(cell, nominal, small_value_grid, mc_draws=4)
    for key in NOMINAL_ARRAYS[:4]:
        assert np.array_equal(arrays[key], nominal[key])
    assert arrays["mc_successes"].min() >= 0 and arrays["mc_successes"].max() <= 4
    # the scoring draw is draw 0; the Monte Carlo draws 1..4 are other draws: their sum is not
    # 4 x the scoring draw's outcomes (at "high" the draws differ)
    assert not np.array_equal(arrays["mc_successes"], 4 * arrays["success"].astype(int))
    one = simulate_robust_cell(cell, nominal, small_value_grid, mc_draws=1)
    assert np.array_equal(one["success"], arrays["success"])  # the scoring draw: fixed
    draw1 = cell.simulate_candidates(nominal["goals"], nominal["candidates"], draw=1)
    assert np.array_equal(one["mc_successes"], draw1.success.reshape(RUNS, CANDIDATES))


def test_a_cell_of_other_candidates_or_no_draws_is_refused(small_value_grid):
    nominal = nominal_runs(small_value_grid)
    cell = Cell("v6_r4", N, 0, 6, ScenarioParams(), small_value_grid, world("low"))  # seed 6
    with pytest.raises(ValueError, match="other candidates"):
        simulate_robust_cell(cell, nominal, small_value_grid, mc_draws=2)
    with pytest.raises(ValueError, match="mc_draws"):
        simulate_robust_cell(cell, nominal, small_value_grid, mc_draws=0)


def test_the_file_round_trips_and_a_damaged_one_is_named(small_value_grid, tmp_path):
    nominal = nominal_runs(small_value_grid)
    cell = Cell("v6_r4", N, 0, 5, ScenarioParams(), small_value_grid, world("low"))
    arrays = simulate_robust_cell(cell, nominal, small_value_grid, mc_draws=1)
    path = tmp_path / "fixed0.npz"
    write_robust_cell(path, arrays)
    back = read_robust_cell(path)
    assert all(np.array_equal(back[k], arrays[k]) for k in ROBUST_ARRAYS)
    short = dict(arrays, mc_successes=arrays["mc_successes"][:2])
    with pytest.raises(DataFileError, match="disagree"):
        write_robust_cell(tmp_path / "bad.npz", short)
    path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(DataFileError, match="fixed0.npz"):
        read_robust_cell(path)
