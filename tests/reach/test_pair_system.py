"""The pair system's pieces agree with each other: the Hamiltonian is ``max_{w_i} min_{w_j} p . f``
of its own dynamics, reached at its optimal control and disturbance, and the dissipation
bounds bound ``|dH/dp|``."""

import itertools

import numpy as np
import pytest

from safeinit.reach import pair_system as ps
from safeinit.reach.dynamics import relative_dynamics

SYSTEM = ps.pair_system(6.0, 1.0)


def _samples(seed, n=400):
    rng = np.random.default_rng(seed)
    rel = np.column_stack([rng.uniform(-25, 25, n), rng.uniform(-25, 25, n),
                           rng.uniform(-np.pi, np.pi, n)])
    grad = rng.normal(size=(n, 3)) * rng.choice([1e-3, 1.0, 10.0], size=(n, 1))
    return rel, grad


def _p_dot_f(x, y, psi, p, w_i, w_j):
    return float(np.dot(p, ps.relative_dynamics(SYSTEM, x, y, np.cos(psi), np.sin(psi), w_i, w_j)))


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


def test_dissipation_bounds_bound_the_hamiltonian_slopes():
    """``|H(p + e_d t) - H(p)| <= alpha_d |t|`` for every axis d (H is Lipschitz in p with these
    constants), and the bound is tight somewhere (it is the max of ``|f_d|`` over the inputs)."""
    rel, grad = _samples(5, 200)
    rng = np.random.default_rng(6)
    tight = np.zeros(3)
    for (x, y, psi), p in zip(rel, grad):
        c, s = np.cos(psi), np.sin(psi)
        alphas = ps.dissipation_bounds(SYSTEM, x, y, c, s)
        corners = [ps.relative_dynamics(SYSTEM, x, y, c, s, wi, wj)
                   for wi, wj in itertools.product((-1.0, 1.0), repeat=2)]
        for d in range(3):
            step = np.zeros(3)
            step[d] = rng.normal()
            slope = abs(ps.hamiltonian(SYSTEM, x, y, c, s, *(p + step))
                        - ps.hamiltonian(SYSTEM, x, y, c, s, *p)) / abs(step[d])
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
