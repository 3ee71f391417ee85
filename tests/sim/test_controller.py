"""Controllers of one step: goal controller, pair values, assignment and the two baselines."""

import numpy as np
import pytest

from safeinit.sim.assignment import NONE, assign_avoiders
from safeinit.sim.controller import (
    CONTROLLERS,
    compute_controls,
    conflict_radius,
    control_work,
    controller_code,
    controller_params,
    goal_turn,
    pair_values,
    team_controls,
)
from safeinit.reach.dynamics import relative_states
from safeinit.sim.simulator import SimulationParams, simulate

V, W_MAX, K_H = 6.0, 1.0, 5.0


def test_goal_controller_aligned_proportional_and_saturated():
    assert goal_turn(0.0, 0.0, 0.0, 10.0, 0.0, V, W_MAX, K_H) == 0.0
    small = np.arctan2(1.0, 20.0)  # 0.05 rad to the left: proportional, below saturation
    assert goal_turn(0.0, 0.0, 0.0, 20.0, 1.0, V, W_MAX, K_H) == pytest.approx(K_H * small * W_MAX)
    assert goal_turn(0.0, 0.0, 0.0, 20.0, -1.0, V, W_MAX, K_H) == pytest.approx(-K_H * small)
    assert goal_turn(0.0, 0.0, 0.0, 10.0, 20.0, V, 0.5, K_H) == 0.5  # saturates at w_max
    assert goal_turn(0.0, 0.0, 0.0, 10.0, -20.0, V, W_MAX, K_H) == -W_MAX


def test_goal_controller_flies_straight_while_goal_is_inside_the_turning_circle():
    # heading +x, minimum turning radius v / w_max = 6: left circle centred at (0, 6)
    assert goal_turn(0.0, 0.0, 0.0, 0.0, 3.0, V, W_MAX, K_H) == 0.0  # inside the left circle
    assert goal_turn(0.0, 0.0, 0.0, 0.0, -3.0, V, W_MAX, K_H) == 0.0  # inside the right circle
    assert goal_turn(0.0, 0.0, 0.0, 0.0, 13.0, V, W_MAX, K_H) == W_MAX  # outside: turn
    assert goal_turn(0.0, 0.0, 0.0, -3.0, 0.5, V, W_MAX, K_H) == W_MAX  # behind, outside circle
    # rotated frame: same geometry heading +y from (1, 1), goal 3 m to the left
    assert goal_turn(1.0, 1.0, np.pi / 2, -2.0, 1.0, V, W_MAX, K_H) == 0.0


@pytest.mark.slow  # about 10 s on a quiet machine
def test_goal_controller_reaches_every_goal_with_gain_5_but_not_with_gain_2():
    """METHOD 3.4: with k_h = 2 a car can miss a goal of radius 1 and circle it until t_max."""
    rng = np.random.default_rng(21)
    runs = 600
    states = np.zeros((runs, 1, 3))
    states[:, 0, 2] = rng.uniform(-np.pi, np.pi, runs)
    goals = rng.uniform(-15.0, 15.0, (runs, 1, 2))
    goals = goals[np.hypot(goals[:, 0, 0], goals[:, 0, 1]) > 1.5]
    states = states[: len(goals)]
    params = SimulationParams(V, 4.0, controller="goal_only", heading_gain=5.0)
    assert simulate(states, goals, None, params).arrived.all()
    weak = simulate(states, goals, None, params.replace(heading_gain=2.0))
    assert weak.timeout.mean() > 0.1


def test_pair_values_match_the_grid_lookup(small_value_grid):
    rng = np.random.default_rng(22)
    n = 5
    states = np.column_stack([rng.uniform(-12, 12, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
    states[4] = [200.0, 0.0, 0.0]  # far from everybody: off the grid
    flying = np.array([True, True, True, False, True])
    values, turns = np.empty((n, n)), np.empty((n, n))
    params = controller_params(SimulationParams(V, 4.0, max_turn_rate=W_MAX), small_value_grid.table,
                               small_value_grid.axes_spec, np.inf)
    pair_values(states, flying, params, values, turns)
    rel = relative_states(states[:, None, :], states[None, :, :])
    expected_v, _ = small_value_grid.lookup(rel)
    expected_turn = small_value_grid.avoidance_turn(rel, W_MAX)
    for i in range(n):
        for j in range(n):
            if i == j or not (flying[i] and flying[j]) or 4 in (i, j):
                assert values[i, j] == np.inf and turns[i, j] == 0.0
            else:
                assert values[i, j] == pytest.approx(expected_v[i, j], abs=1e-12)
                assert turns[i, j] == expected_turn[i, j]


def test_lookup_shortcut_changes_no_decision(small_value_grid):
    """Pairs beyond the conflict radius are not looked up: same controls, partners, conflicts."""
    radius = conflict_radius(small_value_grid, (1.5,))
    assert 15.0 < radius < 25.0
    rng = np.random.default_rng(24)
    for controller in ("assignment", "lowest_value"):
        params = SimulationParams(V, 4.0, controller=controller)
        for _ in range(300):
            n = int(rng.integers(2, 7))
            states = np.column_stack([rng.uniform(-18, 18, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
            goals = rng.uniform(-15, 15, (n, 2))
            full = team_controls(states, goals, small_value_grid, params)
            short = team_controls(states, goals, small_value_grid, params, shortcut=True)
            np.testing.assert_array_equal(full[0], short[0])
            np.testing.assert_array_equal(full[1], short[1])
            skipped = short[2] == np.inf
            assert np.all(full[2][skipped] > 1.5)
            np.testing.assert_array_equal(full[2][~skipped], short[2][~skipped])


def three_in_conflict():
    """Three cars close to each other near the origin, crossing."""
    states = np.array([[-6.0, 0.0, 0.0], [3.0, -5.0, 2.0], [3.0, 5.0, -2.0]])
    goals = np.array([[15.0, 0.0], [-8.0, 13.0], [-8.0, -13.0]])
    return states, goals


@pytest.mark.parametrize("prefer_positive", [False, True])
def test_assignment_controller_avoiders_apply_the_avoidance_turn(small_value_grid, prefer_positive):
    states, goals = three_in_conflict()
    params = SimulationParams(V, 4.0, prefer_positive_avoider=prefer_positive)
    previous = np.array([2, NONE, NONE])
    controls, partners, values = team_controls(states, goals, small_value_grid, params, previous)
    expected = assign_avoiders(values, params.thresholds, previous,
                               prefer_positive_avoider=prefer_positive)
    np.testing.assert_array_equal(partners, expected)
    assert (partners != NONE).sum() == 3  # a triangle: every pair covered
    turns = small_value_grid.avoidance_turn(relative_states(states[:, None], states[None, :]), W_MAX)
    for i, j in enumerate(partners):
        assert controls[i] == turns[i, j]


def test_non_avoiders_and_goal_only_apply_the_goal_controller(small_value_grid):
    states, goals = three_in_conflict()
    states[2] = [3.0, 24.0, 0.0]  # vehicle 2 far away: not in conflict
    for controller in ("assignment", "goal_only"):
        params = SimulationParams(V, 4.0, controller=controller)
        controls, partners, _ = team_controls(states, goals, small_value_grid, params)
        assert partners[2] == NONE
        assert controls[2] == goal_turn(*states[2], *goals[2], V, W_MAX, K_H)
        if controller == "goal_only":
            assert np.all(partners == NONE)
            for i in range(3):
                assert controls[i] == goal_turn(*states[i], *goals[i], V, W_MAX, K_H)


def test_lowest_value_baseline_avoids_its_lowest_value_neighbour(small_value_grid):
    states, goals = three_in_conflict()
    params = SimulationParams(V, 4.0, controller="lowest_value")
    controls, partners, values = team_controls(states, goals, small_value_grid, params)
    for i in range(3):
        j = int(np.argmin(values[i]))
        assert partners[i] == (j if values[i, j] <= 1.5 else NONE)


def test_non_flying_vehicles_get_no_control(small_value_grid):
    states, goals = three_in_conflict()
    params = SimulationParams(V, 4.0)
    controls, partners, values = team_controls(states, goals, small_value_grid, params,
                                               flying=[True, False, True])
    assert controls[1] == 0.0 and partners[1] == NONE
    assert np.all(values[1] == np.inf) and np.all(values[:, 1] == np.inf)


def test_python_body_gives_the_same_controls_as_the_compiled_function(small_value_grid):
    """The reference path runs ``compute_controls.py_func``: it must agree with the compiled code."""
    rng = np.random.default_rng(23)
    g = small_value_grid
    radius = conflict_radius(g, (1.5, 3.0))
    for k in range(200):
        n = int(rng.integers(2, 7))
        states = np.column_stack([rng.uniform(-10, 10, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
        goals = rng.uniform(-15, 15, (n, 2))
        flying = rng.random(n) < 0.85
        previous = rng.integers(-1, n, n)
        previous[previous == np.arange(n)] = NONE
        code = k % 3
        outs = []
        for fn in (compute_controls, compute_controls.py_func):
            work = control_work(n)
            params = controller_params(
                SimulationParams(V, 4.0, max_turn_rate=W_MAX, heading_gain=K_H,
                                 thresholds=(1.5, 3.0), controller=CONTROLLERS[code],
                                 prefer_positive_avoider=bool(k % 2)),
                g.table, g.axes_spec, radius)
            fn(params, states, goals, flying, previous, work)
            outs.append((work.controls, work.partners))
        np.testing.assert_array_equal(outs[0][1], outs[1][1])
        np.testing.assert_allclose(outs[0][0], outs[1][0], rtol=0, atol=1e-12)


def test_unknown_controller_is_rejected():
    assert controller_code("assignment") == 0
    with pytest.raises(ValueError, match="controller"):
        controller_code("random")
