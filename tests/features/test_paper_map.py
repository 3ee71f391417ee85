"""Feature map: counter-clockwise order from the reference (midway or twelve o'clock), no start
across the cut, relabelling invariance, ties."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml

from safeinit.features import paper_map as ft
from safeinit.sim import scenarios as sc


CONFIG = Path(__file__).resolve().parents[2] / "config.yaml"


def states_at(points, headings=None):
    points = np.asarray(points, dtype=float)
    headings = np.zeros(len(points)) if headings is None else np.asarray(headings, dtype=float)
    return np.column_stack([points, headings])


def test_clock_positions_give_counter_clockwise_order():
    # twelve, nine, six, three o'clock, given scrambled
    points = [(10, 0), (0, -10), (0, 10), (-10, 0)]  # 3, 6, 12, 9 o'clock
    order = ft.ccw_order(states_at(points), reference="twelve_oclock")
    np.testing.assert_array_equal(order, [2, 3, 1, 0])
    np.testing.assert_array_equal(ft.order_angle(np.array(points, dtype=float), "twelve_oclock"),
                                  ft.clock_angle(np.array(points, dtype=float)))
    np.testing.assert_allclose(ft.clock_angle(np.array(points, dtype=float)),
                               [1.5 * np.pi, np.pi, 0.0, 0.5 * np.pi])


def test_ties_near_twelve_oclock():
    points = [
        (1e-3, 10.0),    # 0: clockwise of twelve beyond the tolerance -> last
        (-1e-3, 10.0),   # 1: just counter-clockwise of twelve -> after the snapped ones
        (1e-12, 10.0),   # 2: a hair clockwise -> snapped to angle 0
        (0.0, 10.0),     # 3: exactly twelve o'clock -> angle 0, tie with 2, same radius
        (1e-12, 5.0),    # 4: a hair clockwise, nearer -> angle 0, first (nearer wins ties)
        (-10.0, 0.0),    # 5: nine o'clock
    ]
    headings = [0.0, 0.0, 0.2, 0.1, 0.0, 0.0]  # heading breaks the 2 / 3 tie: 3 first
    angle = ft.clock_angle(np.array(points))
    assert angle[2] == 0.0 and angle[3] == 0.0 and angle[4] == 0.0
    assert angle[0] > 6.28
    order = ft.ccw_order(states_at(points, headings), reference="twelve_oclock")
    np.testing.assert_array_equal(order, [4, 3, 2, 1, 5, 0])


def test_snapped_angle_is_never_two_pi():
    angle = ft.clock_angle(np.array([[1e-300, 1.0], [5e-17, 1.0], [-0.0, 1.0], [0.0, -1.0]]))
    assert np.all((angle >= 0) & (angle < 2 * np.pi))
    np.testing.assert_array_equal(angle[:3], 0.0)
    assert angle[3] == pytest.approx(np.pi)


@pytest.mark.parametrize("reference", ft.REFERENCES)
@pytest.mark.parametrize("encoding", ["raw", "cos_sin"])
@pytest.mark.parametrize("n", [4, 5])
def test_permuting_vehicles_leaves_features_unchanged(encoding, reference, n):
    rng = np.random.default_rng(0)
    runs = 64
    states, goals = sc.training_runs(rng, n, runs, sc.ScenarioParams())
    features = ft.feature_vector(states, goals, encoding, reference)
    assert features.shape == (runs, ft.n_features(n, encoding))
    for _ in range(5):
        perm = rng.permutation(n)
        np.testing.assert_array_equal(
            ft.feature_vector(states[:, perm], goals[:, perm], encoding, reference), features)
    # batched and unbatched agree
    np.testing.assert_array_equal(ft.feature_vector(states[3], goals[3], encoding, reference),
                                  features[3])


def test_midway_reference_angles():
    for n in (3, 4, 6):
        assert ft.reference_angle(n) == pytest.approx(np.pi / n)
        slots = sc.nominal_starts(n)[:, :2]
        # slot 1 comes first (pi/N past the reference), slot 0 last (pi/N before it)
        np.testing.assert_allclose(ft.order_angle(slots),
                                   (2 * np.pi * np.arange(n) / n - np.pi / n) % (2 * np.pi))
        np.testing.assert_array_equal(ft.ccw_order(sc.nominal_starts(n)),
                                      list(range(1, n)) + [0])
    assert ft.reference_angle(4, "twelve_oclock") == pytest.approx(np.pi / 2)
    with pytest.raises(ValueError, match="features.reference"):
        ft.reference_angle(4, "noon")


@pytest.mark.parametrize("protocol", sc.PROTOCOLS)
@pytest.mark.parametrize("n", range(3, 11))
def test_no_start_can_cross_the_midway_cut(protocol, n):
    """From the box geometry: the largest angular offset of any start (proposed start, candidate,
    training state) from its slot is below half the slot spacing, so with the midway reference
    the vehicle of slot k is always k-th (slot 0 last) and the cut splits no slot. box_jitter
    (proposed start and candidate each up to a box from the last) reaches twice the box and
    reaches the cut at N = 4 and crosses it from N = 5 on: its starts are only studied, never
    scored by a model."""
    configured = sc.ScenarioParams.from_config(yaml.safe_load(CONFIG.read_text()))
    params = dataclasses.replace(configured, protocol=protocol)
    offset = params.max_angular_offset(n)
    if protocol == "box_jitter" and n >= 4:
        assert offset >= np.pi / n - 1e-12
        return
    assert offset < np.pi / n
    # check it on drawn starts too: the order is the slot order
    rng = np.random.default_rng(n)
    scen = sc.draw_scenarios(rng, n, 300, params)
    cand, _ = sc.draw_candidates(rng, scen.original_states, 10, 0, params,
                                 slot_states=scen.slot_states)
    for states, slots in ((scen.original_states, scen.start_slots),
                          (cand.reshape(-1, n, 3), np.repeat(scen.start_slots, 10, axis=0))):
        order = ft.ccw_order(states)
        np.testing.assert_array_equal(np.take_along_axis(slots, order, axis=1),
                                      np.broadcast_to((np.arange(n) + 1) % n, slots.shape))


def test_twelve_oclock_has_a_seam_at_four_vehicles():
    """The paper-literal reference lies on slot 1 for N = 4: jitter splits that slot's starts."""
    params = sc.ScenarioParams(protocol="jittered")
    scen = sc.draw_scenarios(np.random.default_rng(1), 4, 400, params)
    first = np.take_along_axis(scen.start_slots,
                               ft.ccw_order(scen.original_states, reference="twelve_oclock")[:, :1],
                               axis=1)[:, 0]
    share = np.mean(first == 1)  # slot 1 is at twelve o'clock
    assert 0.3 < share < 0.7
    first_midway = np.take_along_axis(scen.start_slots, ft.ccw_order(scen.original_states)[:, :1],
                                      axis=1)[:, 0]
    assert np.all(first_midway == 1)


def test_identical_states_are_ordered_by_goal():
    states = states_at([(0, 10), (0, 10), (-10, 0)])
    goals = np.array([[5.0, 1.0], [-5.0, 2.0], [0.0, 0.0]])
    a = ft.feature_vector(states, goals)
    b = ft.feature_vector(states[[1, 0, 2]], goals[[1, 0, 2]])
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ft.ccw_order(states, goals), [1, 0, 2])  # gx -5 before 5


def test_feature_layout_and_names():
    states = states_at([(-10, 0), (0, 10)], [0.5, -1.0])  # nine o'clock, twelve o'clock
    goals = np.array([[10.0, 0.0], [0.0, -10.0]])
    raw = ft.feature_vector(states, goals, "raw", "twelve_oclock")
    np.testing.assert_allclose(raw, [0, 10, -1.0, -10, 0, 0.5, 0, -10, 10, 0])
    assert ft.feature_names(2, "raw") == ["qx_0", "qy_0", "th_0", "qx_1", "qy_1", "th_1",
                                          "gx_0", "gy_0", "gx_1", "gy_1"]
    cos_sin = ft.feature_vector(states, goals)  # the default: cos_sin, midway (pi/2 for N = 2)
    np.testing.assert_allclose(cos_sin[:4], [0, 10, np.cos(-1.0), np.sin(-1.0)])
    assert len(ft.feature_names(2, "cos_sin")) == cos_sin.shape[-1] == 12


def test_bad_inputs_raise():
    with pytest.raises(ValueError):
        ft.feature_vector(np.zeros((3, 2)), np.zeros((3, 2)))
    with pytest.raises(ValueError):
        ft.feature_vector(np.zeros((3, 3)), np.zeros((4, 2)))
    with pytest.raises(ValueError):
        ft.feature_vector(np.zeros((3, 3)), np.zeros((3, 2)), "degrees")
    with pytest.raises(ValueError):
        ft.feature_vector(np.zeros((3, 3)), np.zeros((3, 2)), "raw", "noon")
