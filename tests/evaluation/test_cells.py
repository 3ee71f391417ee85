"""The online phase: paired candidates, fixed vehicles, the box, and one small evaluation cell."""

import time

import numpy as np
import pytest

from safeinit.features import paper_map as ft
from safeinit.models import make_model
from safeinit.evaluation.cells import Cell, draw_cell, evaluate_cell, score_candidates
from safeinit.sim.scenarios import PROTOCOLS, ScenarioParams, nominal_goals, nominal_starts
from safeinit.core.seeding import STAGE_EVALUATION, run_generator
from safeinit.sim.simulator import SimulationParams

EVAL = {"n_runs": 12, "n_candidates": 5, "n_bootstrap": 100, "confidence": 0.95, "model": "mlp"}


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


@pytest.mark.parametrize("protocol", PROTOCOLS)
def test_candidates_share_originals_keep_fixed_vehicles_and_stay_in_the_box(protocol):
    params = ScenarioParams(protocol=protocol)
    slots = nominal_starts(4)
    for n_fixed in range(4):
        original, goals, cand, fixed, random_choice = draw_cell(3, "v6_r4", 4, n_fixed, 30, 10, params)
        assert cand.shape == (30, 10, 4, 3) and fixed.sum(axis=1).tolist() == [n_fixed] * 30
        # each vehicle's slot: the nominal start nearest its proposed start
        slot = slots[np.argmin(np.linalg.norm(original[..., None, :2] - slots[:, :2], axis=-1),
                               axis=-1)]
        centre = slot if protocol == "region" else original
        diff = cand - centre[:, None]
        diff[..., 2] = _wrap(diff[..., 2])
        movable = ~np.broadcast_to(fixed[:, None], diff.shape[:3])
        assert np.all(np.abs(diff[..., :2][movable]) <= params.box_xy + 1e-12)
        assert np.all(np.abs(diff[..., 2][movable]) <= params.box_heading + 1e-12)
        # fixed vehicles keep the proposed start in every candidate
        kept = cand - original[:, None]
        assert np.all(kept[~movable] == 0.0)
        # the proposed start lies in the box around the slot for region and box_jitter
        offset = original - slot
        offset[..., 2] = _wrap(offset[..., 2])
        half = (params.origin_jitter_xy if protocol == "jittered" else params.box_xy)
        assert np.all(np.abs(offset[..., :2]) <= half + 1e-12)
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
    cell = Cell("v6_r4", 4, 1, 5, ScenarioParams(), small_value_grid, sim)
    metrics, timing, runs = evaluate_cell(cell, model, EVAL, "raw")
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
    again, _, _ = evaluate_cell(cell, model, EVAL, "raw")
    assert again == metrics


def _todays_draw_cell(seed, setting, n, n_fixed, n_runs, n_candidates):
    """The evaluation draw before the protocol key, written out from its formulas (origin jitter
    +-1 m, +-pi/10 around the slot; candidates in the +-3 m, +-pi/5 box around that start)."""
    starts, goal_points = nominal_starts(n), nominal_goals(n)
    forbidden = np.linalg.norm(starts[:, None, :2] - goal_points[None], axis=-1) < 1e-6
    original = np.empty((n_runs, n, 3))
    goals = np.empty((n_runs, n, 2))
    candidates = np.empty((n_runs, n_candidates, n, 3))
    fixed = np.zeros((n_runs, n), dtype=bool)
    choice = np.empty(n_runs, dtype=np.int64)
    for r in range(n_runs):
        rng = run_generator(seed, STAGE_EVALUATION, setting, n, r)
        slot = rng.permutation(n)
        while True:
            perm = rng.permutation(n)
            if not forbidden[slot, perm].any():
                break
        jxy = rng.uniform(-1.0, 1.0, size=(1, n, 2))
        jth = rng.uniform(-np.pi / 10, np.pi / 10, size=(1, n))
        original[r, :, :2] = starts[slot, :2] + jxy[0]
        original[r, :, 2] = _wrap(starts[slot, 2] + jth[0])
        goals[r] = goal_points[perm]
        rng = run_generator(seed, STAGE_EVALUATION, setting, n, r, n_fixed)
        order = np.argsort(rng.random((1, n)), axis=1)[0]
        fixed[r, order[:n_fixed]] = True
        oxy = rng.uniform(-3.0, 3.0, size=(1, n_candidates, n, 2))[0]
        oth = rng.uniform(-np.pi / 5, np.pi / 5, size=(1, n_candidates, n))[0]
        moved = np.empty((n_candidates, n, 3))
        moved[..., :2] = original[r, :, :2] + oxy
        moved[..., 2] = _wrap(original[r, :, 2] + oth)
        candidates[r] = np.where(fixed[r][None, :, None], original[r][None], moved)
        choice[r] = rng.integers(n_candidates)
    return original, goals, candidates, fixed, choice


@pytest.mark.parametrize("n,n_fixed", [(4, 0), (4, 2), (5, 3), (6, 1)])
def test_jittered_protocol_reproduces_the_first_evaluation_draws(n, n_fixed):
    """protocol: jittered gives exactly the draws of the code before the protocol key."""
    params = ScenarioParams(protocol="jittered")
    got = draw_cell(11, "v5_r5", n, n_fixed, 6, 7, params)
    for a, b in zip(got, _todays_draw_cell(11, "v5_r5", n, n_fixed, 6, 7)):
        np.testing.assert_array_equal(a, b)
    # the paper-literal feature map of those candidates: twelve o'clock order, raw headings
    original, goals, candidates = got[0], got[1], got[2]
    x = ft.feature_vector(candidates[0], np.broadcast_to(goals[0], (7, n, 2)), "raw",
                          "twelve_oclock")
    angle = np.mod(np.arctan2(-candidates[0, ..., 0], candidates[0, ..., 1]), 2 * np.pi)
    order = np.argsort(angle, axis=-1)
    ordered = np.take_along_axis(candidates[0], order[..., None], axis=-2)
    np.testing.assert_array_equal(x[:, :3 * n], ordered.reshape(7, -1))


def test_jittered_protocol_matches_numbers_recorded_from_the_first_code():
    """Recorded from draw_cell(11, "v6_r4", 4, 2, 3, 5, ScenarioParams()) before the change."""
    original, goals, cand, fixed, choice = draw_cell(11, "v6_r4", 4, 2, 3, 5,
                                                     ScenarioParams(protocol="jittered"))
    np.testing.assert_array_equal(original[1, 2], [12.14321694874467, 0.10628136713095104,
                                                   3.1392927620708218])
    np.testing.assert_array_equal(cand[2, 3, 1], [-11.745774457042934, -0.23967111777908343,
                                                  -0.26687826071826626])
    np.testing.assert_array_equal(fixed, [[True, True, False, False], [False, False, True, True],
                                          [True, True, False, False]])
    np.testing.assert_array_equal(choice, [2, 2, 1])
    np.testing.assert_allclose(goals[0], [[-12, 0], [0, -12], [12, 0], [0, 12]], atol=1e-12)


def test_readings_share_slots_goals_fixed_vehicles_and_random_choice():
    draws = {p: draw_cell(5, "v6_r4", 5, 2, 8, 6, ScenarioParams(protocol=p)) for p in PROTOCOLS}
    for p in PROTOCOLS:
        for k in (1, 3, 4):  # goals, fixed masks, random choices
            np.testing.assert_array_equal(draws[p][k], draws["region"][k])
    # region and box_jitter share the proposed starts; only the candidates' centre differs
    np.testing.assert_array_equal(draws["box_jitter"][0], draws["region"][0])
    assert not np.array_equal(draws["box_jitter"][2], draws["region"][2])
