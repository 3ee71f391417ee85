"""The pair system: relative dynamics of two Dubins cars and its Hamilton-Jacobi pieces.

The single source of the pair's maths (docs/method.md section 2), used by the solver
(:mod:`safeinit.reach.hj_solver`), the value grid (:mod:`safeinit.reach.value_grid`) and the controller
(:mod:`safeinit.sim.controller`); laid out after hj_reachability's control- and disturbance-affine
dynamics (one object yields dynamics, Hamiltonian, optimal inputs and dissipation bounds), as
plain numba functions of a :class:`PairSystem` record.

State ``(x, y, psi)``: car j relative to car i in i's body frame (m, m, rad; see
:func:`safeinit.reach.dynamics.relative_state`). Control ``w_i``: car i's turn rate, the avoider, which
maximises the value; disturbance ``w_j``: car j's turn rate, which minimises it; both in
``[-w_max, w_max]`` (rad/s). Both cars fly at ``speed`` ``v`` (m/s). The dynamics are affine in
both inputs,

    f(x, w_i, w_j) = f0(x) + B(x) w_i + D w_j,
    f0 = (-v + v cos psi, v sin psi, 0),   B = (y, -x, -1),   D = (0, 0, 1),

so with ``p = grad V`` (V in metres) the Hamiltonian ``max_{w_i} min_{w_j} p . f`` is

    H(x, p) = p . f0 + w_max |p . B| - w_max |p . D|
            = p1 (-v + v cos psi) + p2 v sin psi + w_max |p1 y - p2 x - p3| - w_max |p3|,

reached at ``w_i* = w_max sign(p . B)`` (:func:`optimal_control`, the avoidance turn) and
``w_j* = -w_max sign(p3)`` (:func:`optimal_disturbance`); and ``|dH/dp_d| <= |f0_d| +
w_max |B_d| + w_max |D_d|`` (:func:`dissipation_bounds`, the Lax-Friedrichs coefficients).

Every function takes ``cos psi`` and ``sin psi`` where it needs the heading (the solver computes
them once per heading node). The expressions are written in a fixed floating-point order (no
``fastmath``): the solver's grids and the controller's decisions depend on their exact bits.
For other modules (e.g. a numba interaction kernel) these are the functions to call.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

PairSystem = namedtuple("PairSystem", ["speed", "max_turn_rate"])
PairSystem.__doc__ = """Parameters of the pair: ``speed`` v of both cars (m/s), ``max_turn_rate``
w_max bounding both turn rates (rad/s). A plain record (floats) that numba functions take."""


def pair_system(speed, max_turn_rate) -> PairSystem:
    """A :class:`PairSystem` with both fields as Python floats (one numba type for every call)."""
    return PairSystem(float(speed), float(max_turn_rate))


@njit(cache=True)
def open_loop_dynamics(system, x, y, cos_psi, sin_psi):
    """``f0 = (-v + v cos psi, v sin psi, 0)`` (m/s, m/s, rad/s): the drift with both cars straight."""
    speed = system.speed
    return -speed + speed * cos_psi, speed * sin_psi, 0.0


@njit(cache=True)
def control_jacobian(x, y):
    """``B = df/dw_i = (y, -x, -1)``: how car i's turn rate moves the relative state."""
    return y, -x, -1.0


@njit(cache=True)
def relative_dynamics(system, x, y, cos_psi, sin_psi, w_i, w_j):
    """``(x', y', psi') = f0 + B w_i + D w_j`` at one state (m/s, m/s, rad/s).

    ``x' = -v + v cos psi + w_i y``, ``y' = v sin psi - w_i x``, ``psi' = w_j - w_i``.
    """
    speed = system.speed
    return (-speed + speed * cos_psi + w_i * y, speed * sin_psi - w_i * x, w_j - w_i)


@njit(cache=True)
def control_switch(x, y, p1, p2, p3):
    """``p . B = p1 y - p2 x - p3``: the coefficient of ``w_i`` in ``p . f`` (m/s per rad/s)."""
    return p1 * y - p2 * x - p3


@njit(cache=True)
def optimal_control(system, x, y, p1, p2, p3):
    """Car i's optimal avoidance turn (rad/s): ``+w_max`` if ``p1 y - p2 x - p3 >= 0``, else ``-w_max``.

    It maximises ``p . f`` over ``w_i``; ties (switch exactly 0, e.g. off the grid where the
    gradient is 0) turn left, ``+w_max``.
    """
    if control_switch(x, y, p1, p2, p3) >= 0.0:
        return system.max_turn_rate
    return -system.max_turn_rate


@njit(cache=True)
def optimal_disturbance(system, p3):
    """Car j's worst-case turn (rad/s), minimising ``p . f``: ``-w_max`` if ``p3 > 0``, else ``+w_max``."""
    if p3 > 0.0:
        return -system.max_turn_rate
    return system.max_turn_rate


@njit(cache=True)
def hamiltonian(system, x, y, cos_psi, sin_psi, p1, p2, p3):
    """``H = max_{w_i} min_{w_j} p . f(x, w_i, w_j)`` (units of V per second; module docstring).

    ``p1 (-v + v cos psi) + p2 v sin psi + w_max |p1 y - p2 x - p3| - w_max |p3|``, in this
    order of operations.
    """
    speed = system.speed
    w_max = system.max_turn_rate
    return (p1 * (-speed + speed * cos_psi) + p2 * speed * sin_psi
            + w_max * abs(control_switch(x, y, p1, p2, p3)) - w_max * abs(p3))


@njit(cache=True)
def dissipation_bounds(system, x, y, cos_psi, sin_psi):
    """Bounds ``(alpha_x, alpha_y, alpha_psi)`` of ``|dH/dp|`` at a state, for Lax-Friedrichs.

    ``alpha_x = |-v + v cos psi| + w_max |y|``, ``alpha_y = |v sin psi| + w_max |x|``,
    ``alpha_psi = 2 w_max`` (m/s, m/s, rad/s): ``|f0| + w_max |B| + w_max |D|`` per axis.
    """
    speed = system.speed
    w_max = system.max_turn_rate
    alpha_x = abs(-speed + speed * cos_psi) + w_max * abs(y)
    alpha_y = abs(speed * sin_psi) + w_max * abs(x)
    alpha_psi = 2.0 * w_max
    return alpha_x, alpha_y, alpha_psi


# --------------------------------------------------------------------------------------------
# numpy versions for arrays of states (Python callers, tests)
# --------------------------------------------------------------------------------------------
def relative_dynamics_array(rel, w_i, w_j, speed):
    """:func:`relative_dynamics` for ``rel[..., 3] = (x, y, psi)``; returns ``[..., 3]`` (m/s, rad/s)."""
    rel = np.asarray(rel, dtype=float)
    x, y, psi = rel[..., 0], rel[..., 1], rel[..., 2]
    out = np.empty_like(rel)
    out[..., 0] = -speed + speed * np.cos(psi) + w_i * y
    out[..., 1] = speed * np.sin(psi) - w_i * x
    out[..., 2] = w_j - w_i
    return out


def optimal_control_array(rel, grad, max_turn_rate):
    """:func:`optimal_control` for ``rel[..., 3]`` and ``grad[..., 3]``; returns ``[...]`` (rad/s)."""
    switch = grad[..., 0] * rel[..., 1] - grad[..., 1] * rel[..., 0] - grad[..., 2]
    return np.where(switch >= 0.0, max_turn_rate, -max_turn_rate)
