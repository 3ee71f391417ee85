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


@njit(cache=True)
def dubins_step(qx, qy, th, w, speed, dt):
    """Advance one Dubins car by ``dt`` seconds holding turn rate ``w`` (zero-order hold).

    The closed-form arc: with ``w != 0`` the car moves on a circle of radius ``speed / |w|``;
    with ``w = 0`` it moves straight. Returns ``(qx, qy, th)`` with ``th`` wrapped.
    """
    if abs(w) < 1e-12:
        nx = qx + speed * dt * np.cos(th)
        ny = qy + speed * dt * np.sin(th)
        nth = th
    else:
        nth = th + w * dt
        r = speed / w
        nx = qx + r * (np.sin(nth) - np.sin(th))
        ny = qy - r * (np.cos(nth) - np.cos(th))
    return nx, ny, (nth + np.pi) % TWO_PI - np.pi


@njit(cache=True)
def relative_state(qx_i, qy_i, th_i, qx_j, qy_j, th_j):
    """Relative state of the ordered pair (i, j) in vehicle i's body frame.

    ``(x, y) = R(-th_i) (p_j - p_i)`` and ``psi = wrap(th_j - th_i)``.
    """
    dx = qx_j - qx_i
    dy = qy_j - qy_i
    c = np.cos(th_i)
    s = np.sin(th_i)
    x = c * dx + s * dy
    y = -s * dx + c * dy
    psi = (th_j - th_i + np.pi) % TWO_PI - np.pi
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
