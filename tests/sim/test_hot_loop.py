"""The simulator's hot loop computes what the plain formulas compute, bit for bit.

Each step function of the kernel was rewritten for speed without changing a value
(docs/method.md section 13, "The simulator, faster"): one sine and cosine per vehicle and step,
the value alone for every pair and the gradient for an avoider only, the cells prefetched before
they are read, ``math.hypot`` only where it can matter, and the angle wrap without ``fmod``. Each
test here writes out the formula the kernel used before and asserts equality with ``==`` (no
tolerance): a change that rounds differently fails.
"""

import math

import numpy as np
import pytest
from numba import njit

from safeinit.reach.dynamics import (TWO_PI, dubins_step, dubins_step_cs, relative_state,
                                     relative_state_cs, wrap_to_pi)
from safeinit.reach.value_grid import interpolate, interpolate_value
from safeinit.sim.controller import (compute_controls, control_work, controller_params,
                                     goal_turn, pair_values)
from safeinit.sim.simulator import SimulationParams, _count_violations, simulate, \
    simulate_reference
from safeinit.reach.pair_system import PairSystem, optimal_control

V, W_MAX, K_H = 6.0, 1.0, 5.0


def _angles():
    """Angles around every boundary of the wrap, and random ones of several sizes."""
    rng = np.random.default_rng(5)
    edges = [0.0, -0.0, math.pi, -math.pi, 3 * math.pi, -3 * math.pi, TWO_PI, -TWO_PI,
             2 * TWO_PI, 5 * math.pi, -5 * math.pi, 1e-300, -1e-300]
    near = [np.nextafter(e, d) for e in edges for d in (-np.inf, np.inf)]
    return np.concatenate([edges, near, rng.uniform(-4 * math.pi, 4 * math.pi, 20000),
                           rng.uniform(-50, 50, 2000), rng.normal(0, 1e-8, 200)])


def test_wrap_to_pi_has_the_bits_of_the_float_modulo():
    for angle in _angles():
        want = (float(angle) + np.pi) % TWO_PI - np.pi
        got = wrap_to_pi(float(angle))
        assert got == want and math.copysign(1, got) == math.copysign(1, want), angle


def test_the_kernels_wrap_equals_the_python_one_in_compiled_code():
    angles = _angles()

    @njit
    def both(a):
        out = np.empty((a.shape[0], 2))
        for k in range(a.shape[0]):
            out[k, 0] = wrap_to_pi(a[k])
            out[k, 1] = (a[k] + np.pi) % TWO_PI - np.pi
        return out

    out = both(angles)
    assert np.array_equal(out[:, 0], out[:, 1])
    assert np.array_equal(np.signbit(out[:, 0]), np.signbit(out[:, 1]))


def _old_dubins_step(qx, qy, th, w, speed, dt):
    if abs(w) < 1e-12:
        return (qx + speed * dt * np.cos(th), qy + speed * dt * np.sin(th),
                (th + np.pi) % TWO_PI - np.pi)
    nth = th + w * dt
    r = speed / w
    return (qx + r * (np.sin(nth) - np.sin(th)), qy - r * (np.cos(nth) - np.cos(th)),
            (nth + np.pi) % TWO_PI - np.pi)


def _old_relative_state(qx_i, qy_i, th_i, qx_j, qy_j, th_j):
    dx, dy = qx_j - qx_i, qy_j - qy_i
    c, s = np.cos(th_i), np.sin(th_i)
    return c * dx + s * dy, -s * dx + c * dy, (th_j - th_i + np.pi) % TWO_PI - np.pi


def test_step_and_relative_state_with_given_trig_match_the_plain_formulas():
    rng = np.random.default_rng(9)
    for _ in range(3000):
        qx, qy, gx, gy = rng.uniform(-30, 30, 4)
        th, th_j = rng.uniform(-np.pi, np.pi, 2)
        w = rng.choice([0.0, 1.0, -1.0, rng.uniform(-1.2, 1.2)])
        c, s = np.cos(th), np.sin(th)
        want = _old_dubins_step(qx, qy, th, w, V, 0.1)
        assert dubins_step_cs(qx, qy, th, c, s, w, V, 0.1) == want
        assert dubins_step(qx, qy, th, w, V, 0.1) == want
        want = _old_relative_state(qx, qy, th, gx, gy, th_j)
        assert relative_state_cs(qx, qy, th, c, s, gx, gy, th_j) == want
        assert relative_state(qx, qy, th, gx, gy, th_j) == want


def _old_goal_turn(qx, qy, th, gx, gy, speed, max_turn_rate, heading_gain):
    bearing = np.arctan2(gy - qy, gx - qx)
    error = (bearing - th + np.pi) % (2.0 * np.pi) - np.pi
    w = max_turn_rate * min(1.0, max(-1.0, heading_gain * error))
    if w == 0.0:
        return 0.0
    radius = speed / max_turn_rate
    side = 1.0 if w > 0.0 else -1.0
    cx, cy = qx - side * radius * np.sin(th), qy + side * radius * np.cos(th)
    return 0.0 if (gx - cx) ** 2 + (gy - cy) ** 2 < radius * radius else w


def test_goal_turn_matches_the_plain_formula():
    rng = np.random.default_rng(10)
    for _ in range(3000):
        qx, qy, gx, gy = rng.uniform(-20, 20, 4)
        th = rng.uniform(-np.pi, np.pi)
        assert goal_turn(qx, qy, th, gx, gy, V, W_MAX, K_H) == \
            _old_goal_turn(qx, qy, th, gx, gy, V, W_MAX, K_H)


def _teams(rng, count, n, spread=12.0):
    states = np.column_stack([rng.uniform(-spread, spread, (count * n, 2)),
                              rng.uniform(-np.pi, np.pi, count * n)]).reshape(count, n, 3)
    return states, rng.uniform(-spread, spread, (count, n, 2)), rng.random((count, n)) < 0.9


@pytest.mark.parametrize("radius", [np.inf, 15.0])
def test_pair_scan_and_avoidance_turns_match_the_full_lookup_of_every_pair(small_value_grid,
                                                                           radius):
    """Values from the value channel alone, prefetched in two passes, and the gradient of an
    avoider only: the same values, turns and controls as the full four-channel lookup of every
    pair that the controller made before."""
    grid, rng = small_value_grid, np.random.default_rng(11)
    system = PairSystem(V, W_MAX)
    states, goals, flying = _teams(rng, 300, 6)
    params = SimulationParams(V, 4.0, max_turn_rate=W_MAX, heading_gain=K_H)
    control = controller_params(params, grid.table, grid.axes_spec, radius, grid.values)
    n = states.shape[1]
    for k in range(states.shape[0]):
        values, turns = np.empty((n, n)), np.empty((n, n))
        pair_values(states[k], flying[k], control, values, turns)
        for i in range(n):
            for j in range(n):
                far = np.hypot(*(states[k, j, :2] - states[k, i, :2])) > radius
                if i == j or not (flying[k, i] and flying[k, j]) or far:
                    assert values[i, j] == np.inf and turns[i, j] == 0.0
                    continue
                x, y, psi = _old_relative_state(*states[k, i], *states[k, j])
                v, p1, p2, p3 = interpolate(grid.table, grid.axes_spec, x, y, psi)
                assert values[i, j] == v == interpolate_value(grid.values, grid.axes_spec,
                                                              x, y, psi)
                assert turns[i, j] == (optimal_control(system, x, y, p1, p2, p3)
                                       if v < np.inf else 0.0)
        work = control_work(n)
        previous = np.full(n, -1, dtype=np.int64)
        compute_controls(control, states[k], goals[k], flying[k], previous, work)
        for i in range(n):
            j = work.partners[i]
            if not flying[k, i]:
                want = 0.0
            elif j >= 0:
                want = turns[i, j]
            else:
                want = _old_goal_turn(*states[k, i], *goals[k, i], V, W_MAX, K_H)
            assert work.controls[i] == want


@njit  # numba's hypot, as the kernel's (Python's math.hypot rounds differently)
def _old_count_violations(state, flying, danger_radius):
    count, closest = 0, np.inf
    for i in range(state.shape[0]):
        for j in range(i + 1, state.shape[0]):
            if flying[i] and flying[j]:
                d = math.hypot(state[j, 0] - state[i, 0], state[j, 1] - state[i, 1])
                closest = min(closest, d)
                if d <= danger_radius:
                    count += 1
    return count, closest


def test_violations_and_closest_distance_match_every_pairs_hypot():
    """``hypot`` only for the pairs near the danger radius or the running minimum: the same
    count and the same minimum, also for pairs at the danger radius to the last bit and for
    near-ties of the minimum."""
    rng = np.random.default_rng(12)
    for k in range(4000):
        n = int(rng.integers(2, 9))
        state = np.column_stack([rng.uniform(-15, 15, (n, 2)), np.zeros(n)])
        if k % 3 == 0:  # a pair exactly at the danger radius (or one ulp either side)
            angle = rng.uniform(0, TWO_PI)
            reach = np.nextafter(4.0, rng.choice([-np.inf, 0.0, np.inf])) if k % 2 else 4.0
            state[1, :2] = state[0, :2] + reach * np.array([np.cos(angle), np.sin(angle)])
        if k % 5 == 0:  # near-ties of the closest pair
            state[2 % n, :2] = state[0, :2] + (state[1, :2] - state[0, :2]) * (1 + 1e-15)
        flying = rng.random(n) < 0.85
        assert _count_violations(state, flying, 4.0) == _old_count_violations(state, flying, 4.0)


@pytest.mark.parametrize("level", ["none", "medium"])
def test_kernel_matches_the_reference_path(small_value_grid, level):
    """The kernel (prefetch, reused trig) against the plain-Python reference path, run by run."""
    from safeinit.core.mismatch import disturbance_from_config
    from safeinit.sim.scenarios import ScenarioParams, draw_scenarios

    scenes = draw_scenarios(np.random.default_rng(13), 5, 40, ScenarioParams())
    params = SimulationParams(V, 4.0, disturbance=disturbance_from_config({"level": level}, 1.0))
    seeds = np.arange(40, dtype=np.uint64) + 3 if params.disturbance is not None else None
    fast = simulate(scenes.original_states, scenes.goals, small_value_grid, params,
                    run_seeds=seeds, record=True)
    slow = simulate_reference(scenes.original_states, scenes.goals, small_value_grid, params,
                              run_seeds=seeds, record=True)
    for name in ("success", "violations", "arrival_time", "min_distance", "steps", "states",
                 "controls", "partners"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name), err_msg=name)
