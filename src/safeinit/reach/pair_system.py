"""The pair system: relative dynamics of two Dubins cars and its Hamilton-Jacobi pieces.

The single source of the pair's maths (docs/method.md section 2), used by the solver
(:mod:`safeinit.reach.hj_solver`), the value grid (:mod:`safeinit.reach.value_grid`) and the controller
(:mod:`safeinit.sim.controller`); laid out after hj_reachability's control- and disturbance-affine
dynamics (one object yields dynamics, Hamiltonian, optimal inputs and dissipation bounds), as
plain numba functions of a :class:`PairSystem` record (or a :class:`RobustPairSystem`, below).

State ``(x, y, psi)``: car j relative to car i in i's body frame (m, m, rad; see
:func:`safeinit.reach.dynamics.relative_state`). Control ``w_i``: car i's turn rate, the avoider, which
maximises the value; car j's turn rate ``w_j`` (the pursuer) minimises it; both in
``[-w_max, w_max]`` (rad/s). Both cars fly at ``speed`` ``v`` (m/s). The dynamics are affine in
both inputs,

    f(x, w_i, w_j) = f0(x) + B(x) w_i + D w_j,
    f0 = (-v + v cos psi, v sin psi, 0),   B = (y, -x, -1),   D = (0, 0, 1),

so with ``p = grad V`` (V in metres) the Hamiltonian ``max_{w_i} min_{w_j} p . f`` is

    H(x, p) = p . f0 + w_max |p . B| - w_max |p . D|
            = p1 (-v + v cos psi) + p2 v sin psi + w_max |p1 y - p2 x - p3| - w_max |p3|,

reached at ``w_i* = w_max sign(p . B)`` (:func:`optimal_control`, the avoidance turn) and
``w_j* = -w_max sign(p3)`` (:func:`optimal_pursuer_turn`); and ``|dH/dp_d| <= |f0_d| +
w_max |B_d| + w_max |D_d|`` (:func:`dissipation_bounds`, the Lax-Friedrichs coefficients).

The robust pair (:class:`RobustPairSystem`, docs/method.md "Robust grid") adds a bounded
disturbance to both cars' turn rates: car i turns at ``w_i + d_i``, car j at ``w_j + d_j``,
``|d_i|, |d_j| <= d_max < w_max``, so ``f = f0 + B (w_i + d_i) + D (w_j + d_j)``
(:func:`relative_dynamics` of the summed turn rates). Both disturbances minimise the value,
with car j, so

    H = max_{w_i} min_{d_i, w_j, d_j} p . f
      = p1 (-v + v cos psi) + p2 v sin psi + (w_max - d_max) |p1 y - p2 x - p3|
        - (w_max + d_max) |p3|,

reached at ``w_i*`` and ``w_j*`` as above, ``d_i* = -d_max sign(p . B)`` and ``d_j* = -d_max
sign(p3)`` (:func:`optimal_disturbance`); ``p . f`` separates into one term per input, so the
order of max and min does not matter. The dissipation bounds are ``|f0_d| + (w_max + d_max)
(|B_d| + |D_d|)``. :func:`hamiltonian` and :func:`dissipation_bounds` take either record: numba
picks the function of the record's type when it compiles a caller, so a :class:`PairSystem`
runs exactly the nominal expressions (the committed grids' bits and speed).

Every function takes ``cos psi`` and ``sin psi`` where it needs the heading (the solver computes
them once per heading node). The expressions are written in a fixed floating-point order (no
``fastmath``): the solver's grids and the controller's decisions depend on their exact bits.
For other modules (e.g. a numba interaction kernel) these are the functions to call.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit, types
from numba.extending import overload

from safeinit.core.specs import GridDisturbance

PairSystem = namedtuple("PairSystem", ["speed", "max_turn_rate"])
PairSystem.__doc__ = """Parameters of the pair: ``speed`` v of both cars (m/s), ``max_turn_rate``
w_max bounding both turn rates (rad/s). A plain record (floats) that numba functions take."""

RobustPairSystem = namedtuple("RobustPairSystem", ["speed", "max_turn_rate", "turn_disturbance"])
RobustPairSystem.__doc__ = """The pair under a bounded disturbance on both cars' turn rates:
``speed`` v and ``max_turn_rate`` w_max as in :class:`PairSystem`, ``turn_disturbance`` d_max
(rad/s, below w_max) bounding ``|d|`` added to each car's turn rate. Floats, like
:class:`PairSystem`."""


def pair_system(speed, max_turn_rate, disturbance=None):
    """The pair's record, fields as Python floats (one numba type for every call): a
    :class:`PairSystem`, or with a nonzero ``disturbance`` (a
    :class:`safeinit.core.specs.GridDisturbance` or its mapping ``{turn_rate: d_max}``) a
    :class:`RobustPairSystem`. Raises ``ValueError`` for a turn disturbance that leaves car i no
    control authority (``d_max >= w_max``)."""
    disturbance = GridDisturbance.of(disturbance)
    if disturbance.is_zero:
        return PairSystem(float(speed), float(max_turn_rate))
    if disturbance.turn_rate >= max_turn_rate:
        raise ValueError(f"turn-rate disturbance {disturbance.turn_rate} must be below the "
                         f"max turn rate {max_turn_rate} (else the avoider has no authority left)")
    return RobustPairSystem(float(speed), float(max_turn_rate), disturbance.turn_rate)


def _is_robust(system_type) -> bool:
    """Whether a numba type is that of a :class:`RobustPairSystem` (at compile time)."""
    return isinstance(system_type, types.BaseNamedTuple) and \
        system_type.instance_class is RobustPairSystem


def turn_disturbance(system):
    """d_max of the record (rad/s): a :class:`RobustPairSystem`'s ``turn_disturbance``, 0.0 for a
    :class:`PairSystem` (in numba too, chosen by the record's type)."""
    return system.turn_disturbance if isinstance(system, RobustPairSystem) else 0.0


@overload(turn_disturbance)
def _turn_disturbance_typed(system):
    if _is_robust(system):
        return lambda system: system.turn_disturbance
    return lambda system: 0.0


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
def optimal_pursuer_turn(system, p3):
    """Car j's worst-case turn (rad/s), minimising ``p . f``: ``-w_max`` if ``p3 > 0``, else ``+w_max``."""
    if p3 > 0.0:
        return -system.max_turn_rate
    return system.max_turn_rate


@njit(cache=True)
def optimal_disturbance(system, x, y, p1, p2, p3):
    """The worst-case turn-rate disturbances ``(d_i, d_j)`` (rad/s) at a state and gradient,
    minimising ``p . f``: ``d_i = -d_max`` if ``p1 y - p2 x - p3 >= 0`` (against the avoidance
    turn, same tie rule) else ``+d_max``; ``d_j = -d_max`` if ``p3 > 0`` else ``+d_max`` (with
    car j's turn, :func:`optimal_pursuer_turn`). ``(0.0, 0.0)`` for a :class:`PairSystem`."""
    d_max = turn_disturbance(system)
    d_i = -d_max if control_switch(x, y, p1, p2, p3) >= 0.0 else d_max
    d_j = -d_max if p3 > 0.0 else d_max
    return d_i, d_j


@njit(cache=True)
def nominal_hamiltonian(system, x, y, cos_psi, sin_psi, p1, p2, p3):
    """:func:`hamiltonian` of a :class:`PairSystem`: ``p1 (-v + v cos psi) + p2 v sin psi +
    w_max |p1 y - p2 x - p3| - w_max |p3|``, in this order of operations."""
    speed = system.speed
    w_max = system.max_turn_rate
    return (p1 * (-speed + speed * cos_psi) + p2 * speed * sin_psi
            + w_max * abs(control_switch(x, y, p1, p2, p3)) - w_max * abs(p3))


@njit(cache=True)
def robust_hamiltonian(system, x, y, cos_psi, sin_psi, p1, p2, p3):
    """:func:`hamiltonian` of a :class:`RobustPairSystem`: ``p1 (-v + v cos psi) + p2 v sin psi
    + (w_max - d_max) |p1 y - p2 x - p3| - (w_max + d_max) |p3|``."""
    speed = system.speed
    w_max = system.max_turn_rate
    d_max = system.turn_disturbance
    return (p1 * (-speed + speed * cos_psi) + p2 * speed * sin_psi
            + (w_max - d_max) * abs(control_switch(x, y, p1, p2, p3)) - (w_max + d_max) * abs(p3))


def hamiltonian(system, x, y, cos_psi, sin_psi, p1, p2, p3):
    """``H = max_{w_i} min_{w_j, d_i, d_j} p . f`` (units of V per second; module docstring):
    :func:`nominal_hamiltonian` of a :class:`PairSystem`, :func:`robust_hamiltonian` of a
    :class:`RobustPairSystem` (in numba chosen by the record's type, when the caller compiles)."""
    impl = robust_hamiltonian if isinstance(system, RobustPairSystem) else nominal_hamiltonian
    return impl(system, x, y, cos_psi, sin_psi, p1, p2, p3)


@overload(hamiltonian)
def _hamiltonian_typed(system, x, y, cos_psi, sin_psi, p1, p2, p3):
    impl = robust_hamiltonian if _is_robust(system) else nominal_hamiltonian

    def typed(system, x, y, cos_psi, sin_psi, p1, p2, p3):
        return impl(system, x, y, cos_psi, sin_psi, p1, p2, p3)
    return typed


@njit(cache=True)
def nominal_dissipation_bounds(system, x, y, cos_psi, sin_psi):
    """:func:`dissipation_bounds` of a :class:`PairSystem`: ``alpha_x = |-v + v cos psi| +
    w_max |y|``, ``alpha_y = |v sin psi| + w_max |x|``, ``alpha_psi = 2 w_max`` (m/s, m/s,
    rad/s): ``|f0| + w_max |B| + w_max |D|`` per axis."""
    speed = system.speed
    w_max = system.max_turn_rate
    alpha_x = abs(-speed + speed * cos_psi) + w_max * abs(y)
    alpha_y = abs(speed * sin_psi) + w_max * abs(x)
    alpha_psi = 2.0 * w_max
    return alpha_x, alpha_y, alpha_psi


@njit(cache=True)
def robust_dissipation_bounds(system, x, y, cos_psi, sin_psi):
    """:func:`dissipation_bounds` of a :class:`RobustPairSystem`, the largest ``|f_d|`` over
    every input and disturbance: the nominal bounds with ``w_max + d_max`` for ``w_max``,
    ``alpha_x = |-v + v cos psi| + (w_max + d_max) |y|``, ``alpha_y = |v sin psi| + (w_max +
    d_max) |x|``, ``alpha_psi = 2 (w_max + d_max)``."""
    widest = PairSystem(system.speed, system.max_turn_rate + system.turn_disturbance)
    return nominal_dissipation_bounds(widest, x, y, cos_psi, sin_psi)


def dissipation_bounds(system, x, y, cos_psi, sin_psi):
    """Bounds ``(alpha_x, alpha_y, alpha_psi)`` of ``|dH/dp|`` at a state, for Lax-Friedrichs:
    :func:`nominal_dissipation_bounds` of a :class:`PairSystem`,
    :func:`robust_dissipation_bounds` of a :class:`RobustPairSystem` (as :func:`hamiltonian`)."""
    impl = (robust_dissipation_bounds if isinstance(system, RobustPairSystem)
            else nominal_dissipation_bounds)
    return impl(system, x, y, cos_psi, sin_psi)


@overload(dissipation_bounds)
def _dissipation_bounds_typed(system, x, y, cos_psi, sin_psi):
    impl = robust_dissipation_bounds if _is_robust(system) else nominal_dissipation_bounds

    def typed(system, x, y, cos_psi, sin_psi):
        return impl(system, x, y, cos_psi, sin_psi)
    return typed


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
