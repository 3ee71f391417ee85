"""Dubins-car dynamics: exact arcs and relative states of ordered pairs (the pair's relative
dynamics and Hamiltonian: :mod:`safeinit.reach.pair_system`).

Units: positions in metres, headings in radians, speeds in m/s, turn rates in rad/s, times in s.
A vehicle state is ``(qx, qy, th)`` with ``qx' = v cos th``, ``qy' = v sin th``, ``th' = w``.
"""

import numpy as np
from numba import njit

# the pair's relative dynamics live with the Hamiltonian they define, in the pair-system module
from safeinit.reach.pair_system import relative_dynamics_array as relative_dynamics  # noqa: F401

TWO_PI = 2.0 * np.pi


@njit(cache=True)
def wrap_angle(angle):
    """Wrap an angle (rad) to ``[-pi, pi)``; works on scalars and arrays."""
    return (angle + np.pi) % TWO_PI - np.pi


@njit(cache=True, inline="always")
def wrap_to_pi(angle):
    """:func:`wrap_angle` of one float, the same bits, mostly without a call to ``fmod``.

    numba's float ``%`` is Python's: ``fmod``, then the divisor added to a remainder of the
    other sign. For ``a = angle + pi`` in ``(0, 2 pi)`` that is ``a``; in ``[2 pi, 4 pi)`` it is
    ``a - 2 pi``, which is exact (Sterbenz), as ``fmod`` is; in ``[-2 pi, 0)`` it is
    ``a + 2 pi``, the very addition Python's ``%`` makes. Zero, larger angles and NaN take
    ``%``. ``fmod`` was a tenth of a disturbed simulation's time."""
    a = angle + np.pi
    if a > 0.0 and a < TWO_PI:
        r = a
    elif a >= TWO_PI and a < 2.0 * TWO_PI:
        r = a - TWO_PI
    elif a < 0.0 and a >= -TWO_PI:
        r = a + TWO_PI
    else:
        r = a % TWO_PI
    return r - np.pi


@njit(cache=True)
def dubins_step(qx, qy, th, w, speed, dt):
    """Advance one Dubins car by ``dt`` seconds holding turn rate ``w`` (zero-order hold).

    The closed-form arc: with ``w != 0`` the car moves on a circle of radius ``speed / |w|``;
    with ``w = 0`` it moves straight. Returns ``(qx, qy, th)`` with ``th`` wrapped.
    """
    return dubins_step_cs(qx, qy, th, np.cos(th), np.sin(th), w, speed, dt)


@njit(cache=True, inline="always")
def dubins_step_cs(qx, qy, th, cos_th, sin_th, w, speed, dt):
    """:func:`dubins_step` given ``cos_th = cos(th)`` and ``sin_th = sin(th)``: the simulator
    computes them once per vehicle and step (:func:`safeinit.sim.controller.heading_trig`), for
    the controller and this step alike; the same bits as computing them here."""
    if abs(w) < 1e-12:
        nx = qx + speed * dt * cos_th
        ny = qy + speed * dt * sin_th
        nth = th
    else:
        nth = th + w * dt
        r = speed / w
        nx = qx + r * (np.sin(nth) - sin_th)
        ny = qy - r * (np.cos(nth) - cos_th)
    return nx, ny, wrap_to_pi(nth)


@njit(cache=True)
def relative_state(qx_i, qy_i, th_i, qx_j, qy_j, th_j):
    """Relative state of the ordered pair (i, j) in vehicle i's body frame.

    ``(x, y) = R(-th_i) (p_j - p_i)`` and ``psi = wrap(th_j - th_i)``.
    """
    return relative_state_cs(qx_i, qy_i, th_i, np.cos(th_i), np.sin(th_i), qx_j, qy_j, th_j)


@njit(cache=True, inline="always")
def relative_state_cs(qx_i, qy_i, th_i, cos_i, sin_i, qx_j, qy_j, th_j):
    """:func:`relative_state` given ``cos_i = cos(th_i)`` and ``sin_i = sin(th_i)`` (one pair
    of them per vehicle and step, not per pair)."""
    dx = qx_j - qx_i
    dy = qy_j - qy_i
    x = cos_i * dx + sin_i * dy
    y = -sin_i * dx + cos_i * dy
    psi = wrap_to_pi(th_j - th_i)
    return x, y, psi


def relative_states(states_i, states_j):
    """Vectorised :func:`relative_state` for arrays ``[..., 3]``; returns ``[..., 3]``."""
    states_i = np.asarray(states_i, dtype=float)
    states_j = np.asarray(states_j, dtype=float)
    dx = states_j[..., 0] - states_i[..., 0]
    dy = states_j[..., 1] - states_i[..., 1]
    c = np.cos(states_i[..., 2])
    s = np.sin(states_i[..., 2])
    out = np.empty(np.broadcast_shapes(states_i.shape, states_j.shape))
    out[..., 0] = c * dx + s * dy
    out[..., 1] = -s * dx + c * dy
    out[..., 2] = wrap_angle(states_j[..., 2] - states_i[..., 2])
    return out
