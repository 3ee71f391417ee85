"""The online phase: paired candidates, fixed vehicles, the box, and one small evaluation cell."""

import time

import numpy as np

from safeinit.models import make_model
from safeinit.online import draw_cell, evaluate_cell, score_candidates
from safeinit.scenarios import ScenarioParams
from safeinit.simulator import SimulationParams

EVAL = {"n_runs": 12, "n_candidates": 5, "n_bootstrap": 100, "confidence": 0.95, "model": "mlp"}


def test_candidates_share_originals_keep_fixed_vehicles_and_stay_in_the_box():
    params = ScenarioParams()
    for n_fixed in range(4):
        original, goals, cand, fixed, random_choice = draw_cell(3, "v6_r4", 4, n_fixed, 30, 10, params)
        assert cand.shape == (30, 10, 4, 3) and fixed.sum(axis=1).tolist() == [n_fixed] * 30
        diff = cand - original[:, None]
        diff[..., 2] = (diff[..., 2] + np.pi) % (2 * np.pi) - np.pi
        assert np.all(np.abs(diff[..., :2]) <= params.box_xy + 1e-12)
        assert np.all(np.abs(diff[..., 2]) <= params.box_heading + 1e-12)
        assert np.all(diff[np.broadcast_to(fixed[:, None], diff.shape[:3])] == 0.0)
        assert np.all((0 <= random_choice) & (random_choice < 10))
        # the original scenario of run r is the same for every N_fixed (paired columns)
        if n_fixed == 0:
            first = (original, goals)
        else:
            assert np.array_equal(original, first[0]) and np.array_equal(goals, first[1])


def test_evaluation_cell_pairs_learned_random_and_all_candidates(small_value_grid):
    sim = SimulationParams(speed=6.0, danger_radius=4.0)
    rng = np.random.default_rng(0)
    model = make_model("logistic", 4, {"logistic": {"C": 1.0}}, random_state=0)
    X = rng.normal(size=(60, 20))
    model.fit(X, (X[:, 0] > 0).astype(int))
    started = time.perf_counter()
    metrics, timing, runs = evaluate_cell("v6_r4", 4, 1, 5, model, small_value_grid, sim,
                                          ScenarioParams(), EVAL, "raw")
    elapsed = time.perf_counter() - started
    r = np.arange(EVAL["n_runs"])
    probabilities = score_candidates(model, runs["candidates"], runs["goals"], "raw")
    assert np.array_equal(runs["learned_choice"], probabilities.argmax(axis=1))
    learned_success = runs["success"][r, runs["learned_choice"]]
    random_success = runs["success"][r, runs["random_choice"]]
    assert metrics["learned_p_s"] == 100 * learned_success.mean()
    assert metrics["random_p_s"] == 100 * random_success.mean()
    assert metrics["oracle_p_s"] == 100 * runs["success"].any(axis=1).mean()
    assert np.isclose(metrics["expected_random_p_s"], 100 * runs["success"].mean())
    # seconds of a part of the call (scoring and choosing), measured: not zero, not the whole call
    assert set(timing) == {"online_time_s"} and 0 < timing["online_time_s"] < elapsed
    again, _, _ = evaluate_cell("v6_r4", 4, 1, 5, model, small_value_grid, sim, ScenarioParams(),
                                EVAL, "raw")
    assert again == metrics
