"""Feature map: counter-clockwise order from twelve o'clock, invariance, ties."""

import numpy as np
import pytest

from safeinit import features as ft
from safeinit import scenarios as sc


def states_at(points, headings=None):
    points = np.asarray(points, dtype=float)
    headings = np.zeros(len(points)) if headings is None else np.asarray(headings, dtype=float)
    return np.column_stack([points, headings])


def test_clock_positions_give_counter_clockwise_order():
    # twelve, nine, six, three o'clock, given scrambled
    points = [(10, 0), (0, -10), (0, 10), (-10, 0)]  # 3, 6, 12, 9 o'clock
    order = ft.ccw_order(states_at(points))
    np.testing.assert_array_equal(order, [2, 3, 1, 0])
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
    order = ft.ccw_order(states_at(points, headings))
    np.testing.assert_array_equal(order, [4, 3, 2, 1, 5, 0])


def test_snapped_angle_is_never_two_pi():
    angle = ft.clock_angle(np.array([[1e-300, 1.0], [5e-17, 1.0], [-0.0, 1.0], [0.0, -1.0]]))
    assert np.all((angle >= 0) & (angle < 2 * np.pi))
    np.testing.assert_array_equal(angle[:3], 0.0)
    assert angle[3] == pytest.approx(np.pi)


@pytest.mark.parametrize("encoding", ["raw", "cos_sin"])
def test_permuting_vehicles_leaves_features_unchanged(encoding):
    rng = np.random.default_rng(0)
    n, runs = 5, 64
    states, goals = sc.training_runs(rng, n, runs, sc.ScenarioParams())
    reference = ft.feature_vector(states, goals, encoding)
    assert reference.shape == (runs, ft.n_features(n, encoding))
    for _ in range(5):
        perm = rng.permutation(n)
        np.testing.assert_array_equal(ft.feature_vector(states[:, perm], goals[:, perm], encoding),
                                      reference)
    # batched and unbatched agree
    np.testing.assert_array_equal(ft.feature_vector(states[3], goals[3], encoding), reference[3])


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
    raw = ft.feature_vector(states, goals)
    np.testing.assert_allclose(raw, [0, 10, -1.0, -10, 0, 0.5, 0, -10, 10, 0])
    assert ft.feature_names(2) == ["qx_0", "qy_0", "th_0", "qx_1", "qy_1", "th_1",
                                   "gx_0", "gy_0", "gx_1", "gy_1"]
    cos_sin = ft.feature_vector(states, goals, "cos_sin")
    np.testing.assert_allclose(cos_sin[:4], [0, 10, np.cos(-1.0), np.sin(-1.0)])
    assert len(ft.feature_names(2, "cos_sin")) == cos_sin.shape[-1] == 12


def test_bad_inputs_raise():
    with pytest.raises(ValueError):
        ft.feature_vector(np.zeros((3, 2)), np.zeros((3, 2)))
    with pytest.raises(ValueError):
        ft.feature_vector(np.zeros((3, 3)), np.zeros((4, 2)))
    with pytest.raises(ValueError):
        ft.feature_vector(np.zeros((3, 3)), np.zeros((3, 2)), "degrees")
