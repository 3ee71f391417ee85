"""Scenarios: nominal geometry, goal permutation rule, protocol readings, box, fixed vehicles,
determinism."""

import itertools
from pathlib import Path

import numpy as np
import pytest
import yaml

from safeinit.sim import scenarios as sc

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


@pytest.mark.parametrize("protocol", sc.PROTOCOLS)
def test_draw_scenarios_jitter_and_goals(protocol):
    params = sc.ScenarioParams(protocol=protocol)
    n, count = 5, 400
    scen = sc.draw_scenarios(np.random.default_rng(3), n, count, params)
    assert scen.original_states.shape == (count, n, 3) and scen.goals.shape == (count, n, 2)
    nominal = sc.nominal_starts(n)[scen.start_slots]
    np.testing.assert_array_equal(scen.slot_states, nominal)
    offset = scen.original_states[..., :2] - nominal[..., :2]
    dth = heading_error(scen.original_states[..., 2], nominal[..., 2])
    # region and box_jitter: the proposed start is uniform in the box around the slot;
    # jittered: slot + origin jitter
    half_xy, half_th = ((params.origin_jitter_xy, params.origin_jitter_heading)
                        if protocol == "jittered" else (params.box_xy, params.box_heading))
    assert np.all(np.abs(offset) <= half_xy) and np.all(dth <= half_th + 1e-12)
    # ... and fills it (not a narrower draw): the largest offsets reach 90% of the half-width
    assert np.abs(offset).max() > 0.9 * half_xy and dth.max() > 0.9 * half_th
    assert np.all(np.abs(scen.original_states[..., 2]) <= np.pi)
    np.testing.assert_array_equal(scen.goals, sc.nominal_goals(n)[scen.goal_slots])
    for row in scen.start_slots:
        assert sorted(row) == list(range(n))


@pytest.mark.parametrize("protocol", sc.PROTOCOLS)
def test_candidates_stay_in_box_and_fixed_vehicles_keep_state(protocol):
    params = sc.ScenarioParams(protocol=protocol)
    rng = np.random.default_rng(11)
    n, runs, n_candidates, n_fixed = 6, 30, 10, 2
    scen = sc.draw_scenarios(rng, n, runs, params)
    original = scen.original_states
    candidates, fixed = sc.draw_candidates(rng, original, n_candidates, n_fixed, params,
                                           slot_states=scen.slot_states)
    assert candidates.shape == (runs, n_candidates, n, 3) and fixed.shape == (runs, n)
    np.testing.assert_array_equal(fixed.sum(axis=1), n_fixed)
    # movable candidates: in the box around the slot (region), around the proposed start (others)
    centre = scen.slot_states if protocol == "region" else original
    movable = ~np.broadcast_to(fixed[:, None, :], candidates.shape[:3])
    around = candidates - centre[:, None]
    assert np.all(np.abs(around[..., :2][movable]) <= params.box_xy)
    assert np.all(heading_error(candidates[..., 2], centre[:, None, :, 2])[movable]
                  <= params.box_heading + 1e-12)
    delta = candidates - original[:, None]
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
    # every start is in the box around some nominal start (the region draw, no origin jitter)
    nominal = sc.nominal_starts(4)[:, :2]
    gap = np.abs(initial[:, :, None, :2] - nominal[None, None]).max(axis=-1).min(axis=-1)
    assert np.all(gap <= PARAMS.box_xy) and gap.max() > PARAMS.origin_jitter_xy + 0.5
    # the same draw whatever the protocol: training data do not depend on it
    for protocol in sc.PROTOCOLS:
        other = sc.training_runs(np.random.default_rng(2021), 4, 50,
                                 sc.ScenarioParams(protocol=protocol))
        np.testing.assert_array_equal(other[0], initial)
        np.testing.assert_array_equal(other[1], goals)
    # ... and it is exactly the region reading's proposed start
    region = sc.draw_scenarios(np.random.default_rng(2021), 4, 50, PARAMS)
    np.testing.assert_array_equal(region.original_states, initial)


def test_params_from_config():
    config = yaml.safe_load((Path(__file__).parents[2] / "config.yaml").read_text())
    params = sc.ScenarioParams.from_config(config)
    assert params.base_radius == config["scenario"]["base_radius"]
    assert params.box_heading == pytest.approx(np.pi / 5)
    assert params.origin_jitter_heading == pytest.approx(np.pi / 10)
    assert params.nominal_radius(6) == pytest.approx(16.0)
    assert params.protocol == config["scenario"]["protocol"] == "region"
    # left out, the protocol is the schema's default (validate_config fills it in)
    from safeinit.pipeline.config import validate_config

    without = {**config, "scenario": {k: v for k, v in config["scenario"].items() if k != "protocol"}}
    assert sc.ScenarioParams.from_config(validate_config(without)).protocol == "region"
    with pytest.raises(ValueError, match="scenario.protocol"):
        sc.ScenarioParams(protocol="boxed")


def test_region_protocol_needs_the_slots():
    scen = sc.draw_scenarios(np.random.default_rng(0), 4, 3, PARAMS)
    with pytest.raises(ValueError, match="slot_states"):
        sc.draw_candidates(np.random.default_rng(0), scen.original_states, 5, 1, PARAMS)


@pytest.mark.parametrize("protocol", sc.PROTOCOLS)
def test_same_slots_goals_and_draws_in_every_protocol(protocol):
    """The readings differ only in the widths and centres: slots, goals and fixed masks agree."""
    base = sc.draw_scenarios(np.random.default_rng(9), 5, 20, PARAMS)
    other = sc.draw_scenarios(np.random.default_rng(9), 5, 20, sc.ScenarioParams(protocol=protocol))
    np.testing.assert_array_equal(other.start_slots, base.start_slots)
    np.testing.assert_array_equal(other.goals, base.goals)
    if protocol == "box_jitter":  # the same proposed start as region
        np.testing.assert_array_equal(other.original_states, base.original_states)


@pytest.mark.parametrize("protocol,limit", [("region", 3.0), ("jittered", 4.0), ("box_jitter", 6.0)])
def test_start_half_width_from_the_box_geometry(protocol, limit):
    """Largest |dx| of any start from its slot, checked against drawn starts."""
    params = sc.ScenarioParams(protocol=protocol)
    assert params.start_half_width_xy() == pytest.approx(limit)
    rng = np.random.default_rng(4)
    scen = sc.draw_scenarios(rng, 4, 500, params)
    cand, _ = sc.draw_candidates(rng, scen.original_states, 10, 0, params,
                                 slot_states=scen.slot_states)
    reach = np.abs(cand[..., :2] - scen.slot_states[:, None, :, :2]).max()
    assert limit * 0.9 < reach <= limit
