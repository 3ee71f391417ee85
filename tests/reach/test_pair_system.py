"""The pair system's pieces agree with each other: the Hamiltonian is ``max_{w_i} min_{w_j} p . f``
of its own dynamics, reached at its optimal control and the pursuer's turn, and the dissipation
bounds bound ``|dH/dp|``; the same for the robust pair (a turn-rate disturbance on both cars,
docs/method.md section 2a), whose Hamiltonian is the brute-force max-min over sampled controls
and disturbances."""

import itertools

import numpy as np
import pytest

from safeinit.reach import pair_system as ps
from safeinit.reach.dynamics import relative_dynamics

SYSTEM = ps.pair_system(6.0, 1.0)
ROBUST = ps.pair_system(6.0, 1.0, {"turn_rate": 0.3})


def _samples(seed, n=400):
    rng = np.random.default_rng(seed)
    rel = np.column_stack([rng.uniform(-25, 25, n), rng.uniform(-25, 25, n),
                           rng.uniform(-np.pi, np.pi, n)])
    grad = rng.normal(size=(n, 3)) * rng.choice([1e-3, 1.0, 10.0], size=(n, 1))
    return rel, grad


def _p_dot_f(x, y, psi, p, w_i, w_j, system=SYSTEM):
    """``p . f`` with car i turning at ``w_i`` and car j at ``w_j`` (disturbances included)."""
    return float(np.dot(p, ps.relative_dynamics(system, x, y, np.cos(psi), np.sin(psi), w_i, w_j)))


@pytest.mark.parametrize("seed", [0, 1])
def test_hamiltonian_is_the_max_min_over_the_turn_rates(seed):
    """``H = max_{w_i} min_{w_j} p . f``: ``p . f`` is affine in each turn rate, so the extremes are
    at ``+-w_max``; H equals the brute-force max-min over them and ``p . f`` at the optimal
    control and disturbance, to round-off."""
    rel, grad = _samples(seed)
    w = SYSTEM.max_turn_rate
    for (x, y, psi), p in zip(rel, grad):
        h = ps.hamiltonian(SYSTEM, x, y, np.cos(psi), np.sin(psi), *p)
        brute = max(min(_p_dot_f(x, y, psi, p, wi, wj) for wj in (-w, w)) for wi in (-w, w))
        scale = 1.0 + np.abs(p).sum() * 40.0
        assert h == pytest.approx(brute, abs=1e-12 * scale)
        u = ps.optimal_control(SYSTEM, x, y, *p)
        d = ps.optimal_pursuer_turn(SYSTEM, p[2])
        assert _p_dot_f(x, y, psi, p, u, d) == pytest.approx(h, abs=1e-12 * scale)
        # the optimal turn is a best response: no other w_i in [-w, w] does better against d
        assert all(_p_dot_f(x, y, psi, p, wi, d) <= h + 1e-12 * scale
                   for wi in np.linspace(-w, w, 5))


@pytest.mark.parametrize("d_max", [0.1, 0.4])
def test_robust_hamiltonian_is_the_brute_force_max_min(d_max):
    """``H = max_{w_i} min_{d_i, w_j, d_j} p . f(w_i + d_i, w_j + d_j)`` over 5 samples of each
    input (the extremes among them; ``p . f`` is affine in each), to round-off; ``p . f`` at
    ``optimal_control``, ``optimal_pursuer_turn`` and ``optimal_disturbance`` is H; no
    disturbance does worse against the optimal turn; and the robust H lies below the nominal
    one by ``d_max (|p . B| + |p3|)``."""
    system = ps.pair_system(6.0, 1.0, {"turn_rate": d_max})
    assert isinstance(system, ps.RobustPairSystem)
    w = system.max_turn_rate
    turns, disturbances = np.linspace(-w, w, 5), np.linspace(-d_max, d_max, 5)
    rel, grad = _samples(int(d_max * 10), 300)
    for (x, y, psi), p in zip(rel, grad):
        c, s = np.cos(psi), np.sin(psi)
        h = ps.hamiltonian(system, x, y, c, s, *p)

        def p_dot_f(u_i, u_j):
            return _p_dot_f(x, y, psi, p, u_i, u_j, system)
        brute = max(min(p_dot_f(wi + di, wj + dj)
                        for di in disturbances for wj in turns for dj in disturbances)
                    for wi in turns)
        scale = 1.0 + np.abs(p).sum() * 40.0
        assert h == pytest.approx(brute, abs=1e-12 * scale)
        w_i, w_j = ps.optimal_control(system, x, y, *p), ps.optimal_pursuer_turn(system, p[2])
        d_i, d_j = ps.optimal_disturbance(system, x, y, *p)
        assert abs(d_i) == abs(d_j) == d_max
        assert p_dot_f(w_i + d_i, w_j + d_j) == pytest.approx(h, abs=1e-12 * scale)
        assert all(p_dot_f(w_i + di, w_j + dj) >= h - 1e-12 * scale
                   for di in disturbances for dj in disturbances)
        assert ps.hamiltonian(SYSTEM, x, y, c, s, *p) - h == pytest.approx(
            d_max * (abs(ps.control_switch(x, y, *p)) + abs(p[2])), abs=1e-12 * scale)
    assert ps.optimal_disturbance(SYSTEM, 1.0, 2.0, 0.1, 0.2, 0.3) == (0.0, 0.0)  # nominal: none


def test_dynamics_are_affine_in_the_turn_rates():
    """``f = f0 + B w_i + D w_j`` with the module's ``f0`` and ``B``, and the numpy version (also
    ``dynamics.relative_dynamics``) equals the scalar one bit for bit."""
    rel, _ = _samples(3, 50)
    rng = np.random.default_rng(4)
    w_i, w_j = rng.uniform(-1, 1, 50), rng.uniform(-1, 1, 50)
    array = relative_dynamics(rel, w_i, w_j, SYSTEM.speed)
    for k, (x, y, psi) in enumerate(rel):
        c, s = np.cos(psi), np.sin(psi)
        f = ps.relative_dynamics(SYSTEM, x, y, c, s, w_i[k], w_j[k])
        assert tuple(array[k]) == f
        f0 = ps.open_loop_dynamics(SYSTEM, x, y, c, s)
        b = ps.control_jacobian(x, y)
        expected = [f0[d] + b[d] * w_i[k] + (1.0 if d == 2 else 0.0) * w_j[k] for d in range(3)]
        np.testing.assert_allclose(f, expected, rtol=1e-14, atol=1e-12)


@pytest.mark.parametrize("system", [SYSTEM, ROBUST], ids=["nominal", "robust"])
def test_dissipation_bounds_bound_the_hamiltonian_slopes(system):
    """``|H(p + e_d t) - H(p)| <= alpha_d |t|`` for every axis d (H is Lipschitz in p with these
    constants), and the bound is tight somewhere (it is the max of ``|f_d|`` over the inputs,
    for the robust pair over the turn rates plus disturbances, ``+-(w_max + d_max)``)."""
    rel, grad = _samples(5, 200)
    rng = np.random.default_rng(6)
    tight = np.zeros(3)
    widest = system.max_turn_rate + ps.turn_disturbance(system)
    for (x, y, psi), p in zip(rel, grad):
        c, s = np.cos(psi), np.sin(psi)
        alphas = ps.dissipation_bounds(system, x, y, c, s)
        corners = [ps.relative_dynamics(system, x, y, c, s, wi, wj)
                   for wi, wj in itertools.product((-widest, widest), repeat=2)]
        for d in range(3):
            step = np.zeros(3)
            step[d] = rng.normal()
            slope = abs(ps.hamiltonian(system, x, y, c, s, *(p + step))
                        - ps.hamiltonian(system, x, y, c, s, *p)) / abs(step[d])
            assert slope <= alphas[d] * (1 + 1e-9) + 1e-9
            tight[d] = max(tight[d], max(abs(f[d]) for f in corners) / alphas[d])
    np.testing.assert_allclose(tight, 1.0, rtol=1e-12)


def test_optimal_control_array_matches_the_scalar_rule():
    rel, grad = _samples(7, 300)
    grad[:5] = 0.0                       # a zero gradient (off the grid) turns left, +w_max
    turns = ps.optimal_control_array(rel, grad, 2.5)
    scalar = [ps.optimal_control(ps.pair_system(6.0, 2.5), x, y, *p) for (x, y, _), p in zip(rel, grad)]
    assert np.array_equal(turns, scalar)
    assert np.all(turns[:5] == 2.5) and set(np.unique(turns)) == {-2.5, 2.5}
