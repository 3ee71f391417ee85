"""The solver's upwind stencils and one solve with a known solution (after hj_reachability's
``finite_differences/upwind_first_test.py``).

* ENO2 and WENO5 left/right derivatives of :mod:`safeinit.reach.hj_solver` against plain numpy
  implementations of the textbook formulas (Newton divided-difference ENO2; Jiang-Shu WENO5 with
  Osher & Fedkiw's epsilon) on random periodic data;
* their order of accuracy on a smooth periodic function at three resolutions;
* a WENO5 / TVD-RK3 solve of the pair system with ``w_max = 0`` (both cars fly straight), whose
  converged value is known in closed form: the closest approach of a straight-line relative
  motion minus ``R_c``.
"""

import numpy as np
import pytest

from safeinit.core.specs import SolverOptions
from safeinit.reach.hj_solver import _eno2_pair, _weno5_pair, solve_value_grid


# ----------------------------------------------------------------------------------------------
# brute-force stencils (numpy, periodic)
# ----------------------------------------------------------------------------------------------
def eno2_brute(u, h):
    """Left and right ENO2 derivatives of periodic ``u``: the first divided difference on the
    upwind cell plus the Newton second-order term of the smoother of the two neighbouring
    three-point stencils (smaller |second divided difference|)."""
    def shift(k):          # u[i + k]
        return np.roll(u, -k)

    def dd2(k):            # second divided difference on nodes i+k-1, i+k, i+k+1
        return (shift(k + 1) - 2.0 * shift(k) + shift(k - 1)) / (2.0 * h * h)

    # left: cell (i-1, i); candidates {i-2, i-1, i} and {i-1, i, i+1}; Q2' = c (2i - x_{i-1} - x_i) = c h
    c = np.where(np.abs(dd2(-1)) <= np.abs(dd2(0)), dd2(-1), dd2(0))
    left = (u - shift(-1)) / h + c * h
    # right: cell (i, i+1); candidates {i-1, i, i+1} and {i, i+1, i+2}; Q2' = c (2i - x_i - x_{i+1}) = -c h
    c = np.where(np.abs(dd2(0)) <= np.abs(dd2(1)), dd2(0), dd2(1))
    right = (shift(1) - u) / h - c * h
    return left, right


def weno5_brute(u, h):
    """Left and right WENO5 derivatives of periodic ``u`` (Jiang & Shu 1996; Osher & Fedkiw
    eq. 3.28-3.35, epsilon = 1e-6 max v_k^2 + 1e-99)."""
    def diff(k):           # D^- u at node i + k: (u[i+k] - u[i+k-1]) / h
        return (np.roll(u, -k) - np.roll(u, -k + 1)) / h

    def combine(v1, v2, v3, v4, v5):
        candidates = [v1 / 3 - 7 * v2 / 6 + 11 * v3 / 6,
                      -v2 / 6 + 5 * v3 / 6 + v4 / 3,
                      v3 / 3 + 5 * v4 / 6 - v5 / 6]
        smoothness = [13 / 12 * (v1 - 2 * v2 + v3) ** 2 + 1 / 4 * (v1 - 4 * v2 + 3 * v3) ** 2,
                      13 / 12 * (v2 - 2 * v3 + v4) ** 2 + 1 / 4 * (v2 - v4) ** 2,
                      13 / 12 * (v3 - 2 * v4 + v5) ** 2 + 1 / 4 * (3 * v3 - 4 * v4 + v5) ** 2]
        eps = 1e-6 * np.max([v1 ** 2, v2 ** 2, v3 ** 2, v4 ** 2, v5 ** 2], axis=0) + 1e-99
        alphas = [d / (s + eps) ** 2 for d, s in zip((0.1, 0.6, 0.3), smoothness)]
        total = sum(alphas)
        return sum((a / total) * phi for a, phi in zip(alphas, candidates))

    left = combine(diff(-2), diff(-1), diff(0), diff(1), diff(2))
    # right: D^+ u at i+2, i+1, i, i-1, i-2, with D^+ u_j = D^- u_{j+1}
    right = combine(diff(3), diff(2), diff(1), diff(0), diff(-1))
    return left, right


def solver_pairs(u, h, scheme):
    """The solver's stencils applied to every node of periodic ``u``."""
    n = u.size
    left, right = np.empty(n), np.empty(n)
    for i in range(n):
        w = [u[(i + k) % n] for k in range(-3, 4)]
        if scheme == "eno2":
            left[i], right[i] = _eno2_pair(*w[1:6], h)
        else:
            left[i], right[i] = _weno5_pair(*w, h)
    return left, right


BRUTE = {"eno2": eno2_brute, "weno5": weno5_brute}


@pytest.mark.parametrize("scheme", ["eno2", "weno5"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_stencils_match_the_textbook_formulas_on_random_data(scheme, seed):
    rng = np.random.default_rng(seed)
    u = rng.normal(size=64) * rng.choice([1e-3, 1.0, 1e3])
    h = rng.uniform(0.05, 2.0)
    left, right = solver_pairs(u, h, scheme)
    want_left, want_right = BRUTE[scheme](u, h)
    scale = np.max(np.abs(u)) / h
    np.testing.assert_allclose(left, want_left, rtol=1e-12, atol=1e-12 * scale)
    np.testing.assert_allclose(right, want_right, rtol=1e-12, atol=1e-12 * scale)
    # the brute force is not the solver's code in disguise: a perturbed weight shows up
    assert not np.allclose(left, want_left + 1e-6 * scale * rng.normal(size=64), rtol=1e-12,
                           atol=1e-12 * scale)


@pytest.mark.parametrize("scheme", ["eno2", "weno5"])
def test_stencils_exact_on_low_degree_polynomials(scheme):
    """ENO2 differentiates quadratics exactly, WENO5 (near-)linear data exactly (no wrap-around:
    the stencils see a window of a non-periodic polynomial)."""
    h = 0.3
    x = h * np.arange(-3, 4) + 0.7
    for coeffs in ([2.0, -1.0], [0.5, 2.0, -1.0]):
        if scheme == "weno5" and len(coeffs) > 2:
            continue
        u = np.polyval(coeffs, x)
        du = np.polyval(np.polyder(coeffs), x[3])
        pair = _eno2_pair(*u[1:6], h) if scheme == "eno2" else _weno5_pair(*u, h)
        np.testing.assert_allclose(pair, (du, du), rtol=0, atol=1e-11)


# ----------------------------------------------------------------------------------------------
# order of accuracy
# ----------------------------------------------------------------------------------------------
def _max_error(scheme, n):
    x = 2.0 * np.pi * np.arange(n) / n
    u = np.sin(x) + 0.3 * np.cos(2.0 * x + 0.4)
    du = np.cos(x) - 0.6 * np.sin(2.0 * x + 0.4)
    left, right = solver_pairs(u, 2.0 * np.pi / n, scheme)
    return max(np.max(np.abs(left - du)), np.max(np.abs(right - du)))


@pytest.mark.parametrize("scheme, low, high", [("eno2", 1.8, 2.3), ("weno5", 4.5, 5.6)])
def test_observed_order_of_accuracy(scheme, low, high):
    """Max-norm error of both one-sided derivatives of ``sin x + 0.3 cos(2x + 0.4)`` at n = 40,
    80, 160 nodes: the observed order ``log2(e_n / e_2n)`` is about 2 for ENO2 and 5 for WENO5.
    Bounds from a measurement (ENO2: 2.00, 2.00; WENO5: 5.18, 5.02), with room on both sides."""
    errors = [_max_error(scheme, n) for n in (40, 80, 160)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > low) & (orders < high)), (errors, orders)


# ----------------------------------------------------------------------------------------------
# a solve with a known solution
# ----------------------------------------------------------------------------------------------
def _closest_approach_value(xs, ys, psis, speed, danger_radius):
    """Exact converged value with both cars straight: the relative position ``p`` moves with
    constant velocity ``f = (-v + v cos psi, v sin psi)``, so ``V = min_{s >= 0} |p + s f| - R_c``."""
    X, Y, P = np.meshgrid(xs, ys, psis, indexing="ij")
    fx, fy = -speed + speed * np.cos(P), speed * np.sin(P)
    speed_sq = fx * fx + fy * fy
    s = np.where(speed_sq > 0, np.maximum(0.0, -(X * fx + Y * fy) / np.where(speed_sq > 0, speed_sq, 1.0)), 0.0)
    return np.hypot(X + s * fx, Y + s * fy) - danger_radius


def test_weno5_tvd_rk3_solve_matches_the_straight_line_solution():
    """33 x 33 x 8 nodes on [-16, 16]^2, v = 6, R_c = 4, w_max = 0, WENO5 / TVD-RK3. Compared on
    the nodes with ``|x|, |y| <= 8`` (their closest approach, and the straight path to it, stay
    inside radius 11.4 m, far from the extrapolated edges) and exact ``V >= 0``: the exact value
    has a kink (``V = -R_c``) along the line of relative motion through the origin, which the
    scheme smooths over a few cells (there the error reaches 0.74 m, about one cell). Measured:
    max error 0.045 m, mean 0.0062 m (on 65 x 65 x 8: 0.012 m and 0.0017 m)."""
    speed, radius = 6.0, 4.0
    options = SolverOptions(x_range=(-16.0, 16.0), y_range=(-16.0, 16.0), n_points=(33, 33, 8),
                            spatial_scheme="weno5", time_scheme="tvd_rk3")
    grid = solve_value_grid(speed, radius, max_turn_rate=0.0, options=options, threads=1)
    exact = _closest_approach_value(grid.x, grid.y, grid.psi, speed, radius)
    inner = (np.abs(grid.x) <= 8.0)[:, None, None] & (np.abs(grid.y) <= 8.0)[None, :, None]
    compared = np.broadcast_to(inner, exact.shape) & (exact >= 0.0)
    assert compared.sum() > 500
    error = np.abs(grid.values - exact)[compared]
    assert error.max() < 0.1, error.max()
    assert error.mean() < 0.015, error.mean()
    # the solve is not trivially exact: the initial value l differs by metres
    assert np.max(np.abs(grid.values - (np.hypot(*np.meshgrid(grid.x, grid.y, indexing="ij"))[
        :, :, None] - radius))[compared]) > 2.0
