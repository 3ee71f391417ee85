"""Scenarios: nominal geometry, goal permutation rule, box, fixed vehicles, determinism."""

import itertools
from pathlib import Path

import numpy as np
import pytest
import yaml

from safeinit import scenarios as sc

PARAMS = sc.ScenarioParams()


def heading_error(a, b):
    return np.abs(sc.wrap_angle(np.asarray(a) - np.asarray(b)))


@pytest.mark.parametrize("n", [3, 4, 5, 6])
def test_nominal_geometry(n):
    starts = sc.nominal_starts(n, 10.0, 2.0)
    goals = sc.nominal_goals(n, 10.0, 2.0)
    radius = 10.0 + 2.0 * (n - 3)
    assert starts.shape == (n, 3) and goals.shape == (n, 2)
    np.testing.assert_allclose(np.hypot(starts[:, 0], starts[:, 1]), radius)
    angle = np.arctan2(starts[:, 1], starts[:, 0]) % (2 * np.pi)
    np.testing.assert_allclose(np.unwrap(angle), 2 * np.pi * np.arange(n) / n, atol=1e-12)
    # heading points to the centre, wrapped to [-pi, pi)
    to_centre = np.arctan2(-starts[:, 1], -starts[:, 0])
    assert np.all(heading_error(starts[:, 2], to_centre) < 1e-12)
    assert np.all((starts[:, 2] >= -np.pi) & (starts[:, 2] < np.pi))
    np.testing.assert_allclose(goals, -starts[:, :2])


def test_four_vehicle_layout_by_hand():
    starts = sc.nominal_starts(4)
    np.testing.assert_allclose(starts[:, :2], [[12, 0], [0, 12], [-12, 0], [0, -12]], atol=1e-12)
    np.testing.assert_allclose(starts[:, 2], [-np.pi, -np.pi / 2, 0, np.pi / 2], atol=1e-12)


def test_goal_on_start_table():
    table4 = sc.goal_on_start_table(4)
    expected = np.zeros((4, 4), dtype=bool)
    expected[np.arange(4), (np.arange(4) + 2) % 4] = True
    np.testing.assert_array_equal(table4, expected)
    assert not sc.goal_on_start_table(5).any()


@pytest.mark.parametrize("n", [4, 5, 6])
def test_goal_permutation_rule(n):
    rng = np.random.default_rng(7)
    starts = sc.nominal_starts(n)[:, :2]
    goals = sc.nominal_goals(n)
    seen = set()
    for _ in range(400):
        slots = rng.permutation(n)
        perm = sc.draw_goal_permutation(rng, n, slots)
        assert sorted(perm) == list(range(n))
        # no vehicle's goal lies on the nominal start it was assigned to
        assert np.all(np.linalg.norm(goals[perm] - starts[slots], axis=1) > 1.0)
        if n == 4:
            seen.add((tuple(slots), tuple(perm)))
    if n == 4:  # every allowed (assignment, goal) pair is reachable: 24 * 9 of them
        allowed = sum(1 for s in itertools.permutations(range(4)) for g in itertools.permutations(range(4))
                      if all(g[k] != (s[k] + 2) % 4 for k in range(4)))
        assert allowed == 24 * 9
        assert len(seen) > 0.75 * allowed


def test_odd_n_accepts_every_permutation():
    rng = np.random.default_rng(1)
    drawn = {tuple(sc.draw_goal_permutation(rng, 3)) for _ in range(300)}
    assert len(drawn) == 6


def test_draw_scenarios_jitter_and_goals():
    n, count = 5, 200
    scen = sc.draw_scenarios(np.random.default_rng(3), n, count, PARAMS)
    assert scen.original_states.shape == (count, n, 3) and scen.goals.shape == (count, n, 2)
    nominal = sc.nominal_starts(n)[scen.start_slots]
    offset = scen.original_states[..., :2] - nominal[..., :2]
    assert np.all(np.abs(offset) <= PARAMS.origin_jitter_xy)
    assert np.all(heading_error(scen.original_states[..., 2], nominal[..., 2])
                  <= PARAMS.origin_jitter_heading + 1e-12)
    assert np.all(np.abs(scen.original_states[..., 2]) <= np.pi)
    np.testing.assert_array_equal(scen.goals, sc.nominal_goals(n)[scen.goal_slots])
    for row in scen.start_slots:
        assert sorted(row) == list(range(n))


def test_candidates_stay_in_box_and_fixed_vehicles_keep_state():
    rng = np.random.default_rng(11)
    n, runs, n_candidates, n_fixed = 6, 30, 10, 2
    original = sc.draw_scenarios(rng, n, runs, PARAMS).original_states
    candidates, fixed = sc.draw_candidates(rng, original, n_candidates, n_fixed, PARAMS)
    assert candidates.shape == (runs, n_candidates, n, 3) and fixed.shape == (runs, n)
    np.testing.assert_array_equal(fixed.sum(axis=1), n_fixed)
    delta = candidates - original[:, None]
    assert np.all(np.abs(delta[..., :2]) <= PARAMS.box_xy)
    assert np.all(heading_error(candidates[..., 2], original[:, None, :, 2])
                  <= PARAMS.box_heading + 1e-12)
    assert np.all((candidates[..., 2] >= -np.pi) & (candidates[..., 2] < np.pi))
    fixed_every_candidate = np.broadcast_to(fixed[:, None, :], candidates.shape[:3])
    np.testing.assert_array_equal(candidates[fixed_every_candidate],
                                  np.broadcast_to(original[:, None], candidates.shape)[fixed_every_candidate])
    moved = ~fixed_every_candidate
    assert np.all(np.any(delta[moved] != 0, axis=-1))


def test_fixed_mask_is_uniform_over_vehicles():
    mask = sc.draw_fixed_mask(np.random.default_rng(5), 4, 1, 4000)
    np.testing.assert_array_equal(mask.sum(axis=1), 1)
    share = mask.mean(axis=0)
    assert np.all(np.abs(share - 0.25) < 0.04)
    assert sc.draw_fixed_mask(np.random.default_rng(5), 4, 0).shape == (4,)
    with pytest.raises(ValueError):
        sc.draw_fixed_mask(np.random.default_rng(5), 4, 5)


def test_training_runs_and_determinism():
    first = sc.training_runs(np.random.default_rng(2021), 4, 50, PARAMS)
    again = sc.training_runs(np.random.default_rng(2021), 4, 50, PARAMS)
    other = sc.training_runs(np.random.default_rng(2022), 4, 50, PARAMS)
    for a, b in zip(first, again):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(first[0], other[0])
    initial, goals = first
    assert initial.shape == (50, 4, 3) and goals.shape == (50, 4, 2)
    # every start is within jitter + box of some nominal start
    nominal = sc.nominal_starts(4)[:, :2]
    gap = np.abs(initial[:, :, None, :2] - nominal[None, None]).max(axis=-1).min(axis=-1)
    assert np.all(gap <= PARAMS.origin_jitter_xy + PARAMS.box_xy)


def test_params_from_config():
    config = yaml.safe_load((Path(__file__).parents[1] / "config.yaml").read_text())
    params = sc.ScenarioParams.from_config(config)
    assert params.base_radius == config["scenario"]["base_radius"]
    assert params.box_heading == pytest.approx(np.pi / 5)
    assert params.origin_jitter_heading == pytest.approx(np.pi / 10)
    assert params.nominal_radius(6) == pytest.approx(16.0)
