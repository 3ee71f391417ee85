"""Hamilton-Jacobi solver for the pairwise collision-avoidance value of two Dubins cars.

It solves the backward reachable tube, converged in time,

    D_tau V = min(0, H(x, D_x V)),   V(tau = 0) = l(x) = sqrt(x^2 + y^2) - R_c,

in time-to-go ``tau``, with the Hamiltonian of docs/method.md section 2 (car i maximises, car j
minimises):

    H = p1 (-v + v cos psi) + p2 v sin psi + w_max |p1 y - p2 x - p3| - w_max |p3|,

or, with a disturbance (``value_grid.disturbance``), the robust pair's Hamiltonian (section 2,
"Robust grid"; :mod:`safeinit.reach.pair_system`), whose disturbances also minimise.

The pieces, each in its own place, after hj_reachability's layout:

* :mod:`safeinit.reach.pair_system` -- the pair's Hamiltonian and its partial-derivative bounds
  (``alpha``), shared with the value-grid lookup and the controller;
* :class:`SolverAxes` -- the grid's node coordinates and spacings, one record for the kernels;
* :func:`_eno2_pair`, :func:`_weno5_pair` -- upwind left/right derivatives along one axis;
* :func:`_rate` -- the local Lax-Friedrichs numerical Hamiltonian on every node;
* :func:`_step_tvd_rk` -- one TVD Runge-Kutta time step;
* :func:`solve_value_grid` -- CFL-limited time stepping until converged.

Boundaries: ``psi`` is periodic; at the ``x``/``y`` edges the ghost nodes are extrapolated
linearly (far from the danger disk ``V`` is close to a distance, which is linear).
"""

import math
import time
from collections import namedtuple

import numpy as np
from numba import get_num_threads, njit, prange, set_num_threads

from safeinit.core.specs import GridDisturbance, SolverOptions
from safeinit.reach.pair_system import dissipation_bounds, hamiltonian, pair_system
from safeinit.reach.value_grid import ValueGrid

GHOST = 3  # ghost layers: WENO5 needs three, ENO2 two
SPATIAL_SCHEMES = ("eno2", "weno5")
TIME_SCHEMES = {"tvd_rk2": 2, "tvd_rk3": 3}


class ConvergenceError(RuntimeError):
    """The value function did not converge within the configured simulated-time limit."""


SolverAxes = namedtuple("SolverAxes", ["xs", "ys", "psis", "cos_psi", "sin_psi", "dx", "dy", "dpsi"])
SolverAxes.__doc__ = """The solver's grid: node coordinates ``xs[nx]``, ``ys[ny]`` (m), ``psis[npsi]`` (rad),
``cos_psi``/``sin_psi`` of the heading nodes (computed once), spacings ``dx``, ``dy`` (m) and
``dpsi`` (rad). Built by :func:`solver_axes`."""


def solver_axes(xs, ys, psis):
    """The :class:`SolverAxes` of node coordinates ``xs``, ``ys``, ``psis`` (:func:`grid_axes`)."""
    return SolverAxes(xs, ys, psis, np.cos(psis), np.sin(psis), xs[1] - xs[0], ys[1] - ys[0],
                      2.0 * np.pi / psis.size)


@njit(cache=True)
def _eno2_pair(um2, um1, u0, up1, up2, h):
    """Second-order ENO left and right derivatives at node 0 from five neighbours."""
    d2m = um2 - 2.0 * um1 + u0
    d20 = um1 - 2.0 * u0 + up1
    d2p = u0 - 2.0 * up1 + up2
    left_curv = d2m if abs(d2m) < abs(d20) else d20
    right_curv = d20 if abs(d20) < abs(d2p) else d2p
    left = (u0 - um1 + 0.5 * left_curv) / h
    right = (up1 - u0 - 0.5 * right_curv) / h
    return left, right


@njit(cache=True)
def _weno5_one(v1, v2, v3, v4, v5):
    """Fifth-order WENO combination of five one-sided differences (Osher & Fedkiw 3.4)."""
    phi1 = v1 / 3.0 - 7.0 * v2 / 6.0 + 11.0 * v3 / 6.0
    phi2 = -v2 / 6.0 + 5.0 * v3 / 6.0 + v4 / 3.0
    phi3 = v3 / 3.0 + 5.0 * v4 / 6.0 - v5 / 6.0
    s1 = 13.0 / 12.0 * (v1 - 2.0 * v2 + v3) ** 2 + 0.25 * (v1 - 4.0 * v2 + 3.0 * v3) ** 2
    s2 = 13.0 / 12.0 * (v2 - 2.0 * v3 + v4) ** 2 + 0.25 * (v2 - v4) ** 2
    s3 = 13.0 / 12.0 * (v3 - 2.0 * v4 + v5) ** 2 + 0.25 * (3.0 * v3 - 4.0 * v4 + v5) ** 2
    eps = 1e-6 * max(v1 * v1, v2 * v2, v3 * v3, v4 * v4, v5 * v5) + 1e-99
    a1 = 0.1 / (s1 + eps) ** 2
    a2 = 0.6 / (s2 + eps) ** 2
    a3 = 0.3 / (s3 + eps) ** 2
    return (a1 * phi1 + a2 * phi2 + a3 * phi3) / (a1 + a2 + a3)


@njit(cache=True)
def _weno5_pair(um3, um2, um1, u0, up1, up2, up3, h):
    """Fifth-order WENO left and right derivatives at node 0 from seven neighbours."""
    d_m2 = (um2 - um3) / h
    d_m1 = (um1 - um2) / h
    d_0 = (u0 - um1) / h
    d_p1 = (up1 - u0) / h
    d_p2 = (up2 - up1) / h
    d_p3 = (up3 - up2) / h
    left = _weno5_one(d_m2, d_m1, d_0, d_p1, d_p2)
    right = _weno5_one(d_p3, d_p2, d_p1, d_0, d_m1)
    return left, right


@njit(cache=True, parallel=True)
def _fill_ghosts(values, padded):
    """Copy ``values`` into the padded buffer: periodic in psi, linear extrapolation in x, y."""
    nx, ny, npsi = values.shape
    g = GHOST
    for i in prange(nx):
        for j in range(ny):
            for k in range(npsi):
                padded[i + g, j + g, k + g] = values[i, j, k]
            for k in range(g):
                padded[i + g, j + g, k] = values[i, j, npsi - g + k]
                padded[i + g, j + g, npsi + g + k] = values[i, j, k]
    for i in prange(nx):
        for k in range(npsi + 2 * g):
            lo = padded[i + g, g, k]
            lo_slope = lo - padded[i + g, g + 1, k]
            hi = padded[i + g, ny + g - 1, k]
            hi_slope = hi - padded[i + g, ny + g - 2, k]
            for m in range(1, g + 1):
                padded[i + g, g - m, k] = lo + m * lo_slope
                padded[i + g, ny + g - 1 + m, k] = hi + m * hi_slope
    for j in prange(ny + 2 * g):
        for k in range(npsi + 2 * g):
            lo = padded[g, j, k]
            lo_slope = lo - padded[g + 1, j, k]
            hi = padded[nx + g - 1, j, k]
            hi_slope = hi - padded[nx + g - 2, j, k]
            for m in range(1, g + 1):
                padded[g - m, j, k] = lo + m * lo_slope
                padded[nx + g - 1 + m, j, k] = hi + m * hi_slope


@njit(cache=True)
def _eno2_axis(p, i, j, k, di, dj, dk, h):
    """ENO2 left/right derivatives along the axis ``(di, dj, dk)`` at padded node ``(i, j, k)``."""
    return _eno2_pair(p[i - 2 * di, j - 2 * dj, k - 2 * dk], p[i - di, j - dj, k - dk], p[i, j, k],
                      p[i + di, j + dj, k + dk], p[i + 2 * di, j + 2 * dj, k + 2 * dk], h)


@njit(cache=True)
def _weno5_axis(p, i, j, k, di, dj, dk, h):
    """WENO5 left/right derivatives along the axis ``(di, dj, dk)`` at padded node ``(i, j, k)``."""
    return _weno5_pair(p[i - 3 * di, j - 3 * dj, k - 3 * dk], p[i - 2 * di, j - 2 * dj, k - 2 * dk],
                       p[i - di, j - dj, k - dk], p[i, j, k], p[i + di, j + dj, k + dk],
                       p[i + 2 * di, j + 2 * dj, k + 2 * dk], p[i + 3 * di, j + 3 * dj, k + 3 * dk], h)


@njit(cache=True, parallel=True)
def _rate(padded, axes, system, weno, out):
    """``D_tau V = min(0, H_LLF)`` on every node, local Lax-Friedrichs numerical Hamiltonian.

    ``padded`` the values with ghost layers (:func:`_fill_ghosts`), ``axes`` a
    :class:`SolverAxes`, ``system`` a :class:`~safeinit.reach.pair_system.PairSystem` (or a
    ``RobustPairSystem``: numba compiles one kernel per record type), ``weno`` True
    for WENO5 (else ENO2) derivatives; writes ``out[nx, ny, npsi]``. In time-to-go the equation
    is ``V_tau = H``; its upwind-stable Lax-Friedrichs form is
    ``H(x, (p+ + p-)/2) + sum_d alpha_d (p+_d - p-_d) / 2``.
    """
    xs, ys, cos_psi, sin_psi = axes.xs, axes.ys, axes.cos_psi, axes.sin_psi
    dx, dy, dpsi = axes.dx, axes.dy, axes.dpsi
    nx, ny, npsi = out.shape
    g = GHOST
    for i in prange(nx):
        x = xs[i]
        for j in range(ny):
            y = ys[j]
            for k in range(npsi):
                cp, sp = cos_psi[k], sin_psi[k]
                a, b, c = i + g, j + g, k + g
                if weno:
                    l1, r1 = _weno5_axis(padded, a, b, c, 1, 0, 0, dx)
                    l2, r2 = _weno5_axis(padded, a, b, c, 0, 1, 0, dy)
                    l3, r3 = _weno5_axis(padded, a, b, c, 0, 0, 1, dpsi)
                else:
                    l1, r1 = _eno2_axis(padded, a, b, c, 1, 0, 0, dx)
                    l2, r2 = _eno2_axis(padded, a, b, c, 0, 1, 0, dy)
                    l3, r3 = _eno2_axis(padded, a, b, c, 0, 0, 1, dpsi)
                h = hamiltonian(system, x, y, cp, sp, 0.5 * (l1 + r1), 0.5 * (l2 + r2),
                                0.5 * (l3 + r3))
                ax, ay, ap = dissipation_bounds(system, x, y, cp, sp)
                h += 0.5 * (ax * (r1 - l1) + ay * (r2 - l2) + ap * (r3 - l3))
                out[i, j, k] = h if h < 0.0 else 0.0


@njit(cache=True)
def max_cfl_rate(axes, system):
    """``max over nodes of sum_d alpha_d / h_d`` (1/s): the CFL step is ``cfl`` over this.

    ``axes`` a :class:`SolverAxes`, ``system`` a :class:`~safeinit.reach.pair_system.PairSystem`.
    """
    xs, ys, psis = axes.xs, axes.ys, axes.psis
    dx, dy, dpsi = axes.dx, axes.dy, axes.dpsi
    best = 0.0
    for i in range(xs.size):
        for j in range(ys.size):
            for k in range(psis.size):
                ax, ay, ap = dissipation_bounds(system, xs[i], ys[j], math.cos(psis[k]),
                                                math.sin(psis[k]))
                r = ax / dx + ay / dy + ap / dpsi
                if r > best:
                    best = r
    return best


class _Stepper:
    """TVD Runge-Kutta stepping of ``V_tau = L(V)`` with preallocated buffers."""

    def __init__(self, shape, axes, system, spatial_scheme, order):
        self.axes, self.system = axes, system
        self.weno = spatial_scheme == "weno5"
        self.order = order
        g2 = 2 * GHOST
        self.padded = np.empty((shape[0] + g2, shape[1] + g2, shape[2] + g2))
        self.rate = np.empty(shape)
        self.stage1 = np.empty(shape)
        self.stage2 = np.empty(shape)

    def _euler(self, values, dt, out):
        _fill_ghosts(values, self.padded)
        _rate(self.padded, self.axes, self.system, self.weno, self.rate)
        np.multiply(self.rate, dt, out=out)
        out += values

    def step(self, values, dt):
        """Advance ``values`` in place by ``dt`` of time-to-go (TVD RK2 or RK3)."""
        u1, u2 = self.stage1, self.stage2
        self._euler(values, dt, u1)
        if self.order == 2:
            self._euler(u1, dt, u2)
            values += u2
            values *= 0.5
        else:
            self._euler(u1, dt, u2)
            u2 *= 0.25
            u2 += 0.75 * values
            self._euler(u2, dt, u1)
            values *= 1.0 / 3.0
            values += (2.0 / 3.0) * u1


def grid_axes(x_range, y_range, n_points):
    """Node coordinates: ``x``, ``y`` with endpoints included, ``psi`` periodic from ``-pi``."""
    nx, ny, npsi = (int(n) for n in n_points)
    xs = np.linspace(float(x_range[0]), float(x_range[1]), nx)
    ys = np.linspace(float(y_range[0]), float(y_range[1]), ny)
    psis = -np.pi + 2.0 * np.pi * np.arange(npsi) / npsi
    return xs, ys, psis


def target_function(xs, ys, psis, danger_radius):
    """``l(x, y, psi) = sqrt(x^2 + y^2) - R_c`` on the grid (m)."""
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    dist = np.sqrt(X * X + Y * Y) - danger_radius
    return np.repeat(dist[:, :, None], psis.size, axis=2)


def grid_gradient(values, xs, ys):
    """Central-difference gradient of ``values`` (one-sided at x/y edges, periodic in psi)."""
    dpsi = 2.0 * np.pi / values.shape[2]
    grad = np.empty(values.shape + (3,))
    grad[..., 0] = np.gradient(values, xs, axis=0)
    grad[..., 1] = np.gradient(values, ys, axis=1)
    grad[..., 2] = (np.roll(values, -1, axis=2) - np.roll(values, 1, axis=2)) / (2.0 * dpsi)
    return grad


def solve_value_grid(speed, danger_radius, *, max_turn_rate=1.0, disturbance=None,
                     options: SolverOptions = SolverOptions(), threads=None, progress=None):
    """Solve the pairwise value function to convergence and return a :class:`ValueGrid`.

    The pair: ``speed`` (m/s), ``danger_radius`` R_c (m), ``max_turn_rate`` w_max (rad/s),
    ``disturbance`` (a :class:`safeinit.core.specs.GridDisturbance` or its mapping; ``None`` or zero:
    the nominal pair, solved exactly as without the argument; else the robust pair of
    :func:`safeinit.reach.pair_system.pair_system`, recorded in the metadata); the
    domain, grid, schemes and stopping rule: ``options``
    (:class:`safeinit.core.specs.SolverOptions`; a setting's: ``GridSpec.solver_options()``).
    Time-steps ``D_tau V = min(0, H)`` with CFL-limited steps until the largest change of ``V``
    over ``options.residual_window`` seconds of simulated time is below ``options.tolerance``
    (m), and raises :class:`ConvergenceError` if that has not happened by ``options.time_limit``
    seconds. ``threads``: numba threads (``None``: leave numba's setting), which never changes
    the grid. ``progress``, if given, is called with a line of text after each residual window.
    """
    x_range, y_range, n_points = options.x_range, options.y_range, options.n_points
    spatial_scheme, time_scheme, cfl = options.spatial_scheme, options.time_scheme, options.cfl
    tolerance, residual_window = options.tolerance, options.residual_window
    time_limit = options.time_limit
    if spatial_scheme not in SPATIAL_SCHEMES:
        raise ValueError(f"spatial_scheme must be one of {SPATIAL_SCHEMES}, got {spatial_scheme!r}")
    if time_scheme not in TIME_SCHEMES:
        raise ValueError(f"time_scheme must be one of {tuple(TIME_SCHEMES)}, got {time_scheme!r}")
    if min(int(n) for n in n_points) < 3:
        raise ValueError(f"n_points needs at least 3 nodes per axis, got {tuple(n_points)}")
    disturbance = GridDisturbance.of(disturbance)
    system = pair_system(speed, max_turn_rate, disturbance)
    previous_threads = get_num_threads()
    if threads:
        set_num_threads(int(threads))
    try:
        started = time.perf_counter()
        xs, ys, psis = grid_axes(x_range, y_range, n_points)
        values = target_function(xs, ys, psis, danger_radius)
        axes = solver_axes(xs, ys, psis)
        stepper = _Stepper(values.shape, axes, system, spatial_scheme, TIME_SCHEMES[time_scheme])
        dt_max = cfl / max_cfl_rate(axes, system)
        steps_per_window = int(math.ceil(residual_window / dt_max - 1e-9))
        dt = residual_window / steps_per_window
        simulated, steps, residual, history = 0.0, 0, math.inf, []
        while residual >= tolerance:
            if simulated >= time_limit - 1e-9:
                raise ConvergenceError(
                    f"value grid (v={speed}, R_c={danger_radius}, n_points={tuple(n_points)}) not "
                    f"converged after {simulated:.1f} s of simulated time: residual {residual:.3g} "
                    f">= tolerance {tolerance:g}; raise value_grid.time_limit or check the grid")
            snapshot = values.copy()
            for _ in range(steps_per_window):
                stepper.step(values, dt)
            steps += steps_per_window
            simulated += residual_window
            residual = float(np.max(np.abs(values - snapshot)))
            history.append(residual)
            if progress is not None:
                progress(f"t = {simulated:5.1f} s  steps = {steps:6d}  residual = {residual:.3e}  "
                         f"unsafe = {np.mean(values <= 0):.4f}  "
                         f"wall = {time.perf_counter() - started:6.1f} s")
        gradient = grid_gradient(values, xs, ys)
        wall = time.perf_counter() - started
    finally:
        set_num_threads(previous_threads)
    metadata = {
        "speed": float(speed), "danger_radius": float(danger_radius),
        "max_turn_rate": float(max_turn_rate), "x_range": [float(v) for v in x_range],
        "y_range": [float(v) for v in y_range], "n_points": [int(n) for n in n_points],
        "spatial_scheme": spatial_scheme, "time_scheme": time_scheme, "cfl": float(cfl),
        "dt": dt, "time_steps": steps, "simulated_time": simulated, "tolerance": float(tolerance),
        "residual_window": float(residual_window), "final_residual": residual,
        "residual_history": history, "wall_time_s": wall,
        "unsafe_fraction": float(np.mean(values <= 0.0)),
    }
    if not disturbance.is_zero:  # a nominal grid's metadata stays as it was
        metadata["disturbance"] = disturbance.as_dict()
    return ValueGrid(xs, ys, psis, values, gradient, metadata)
