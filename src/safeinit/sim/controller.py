"""Turn-rate controllers of one simulation step (docs/method.md section 3).

* :func:`goal_turn` -- the goal controller ``w = w_max sat(k_h wrap(bearing - th))``, flying
  straight while the goal lies inside the minimum turning circle on the side it would turn to;
* :func:`pair_values` -- ``V_ij`` and the avoidance turn ``w*_ij`` of every ordered pair of
  flying vehicles, from the value grid;
* :func:`compute_controls` -- one step of a whole team under one of the controllers
  ``"assignment"`` (the safety-aware controller: conflicts, integer program, avoiders apply
  ``w*_ij``, the others their goal controller), ``"lowest_value"`` (each vehicle avoids its
  lowest-value neighbour when that value is at or below the threshold, no coordination) or
  ``"goal_only"`` (no safety).

All of them are numba functions: the simulator kernel calls them for every run and step, and the
reference path of the simulator calls the very same functions (``.py_func`` of the step), so
there is one implementation of the science.  Their parameters travel as one record,
:class:`ControllerParams` (built by :func:`controller_params`), their work and output arrays as
another, :class:`ControlWork`.  Units: m, s, rad, rad/s; values in metres.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

from safeinit.reach import pair_system, value_grid
from safeinit.sim.assignment import NONE, assign_avoiders_into, assignment_work
from safeinit.reach.dynamics import relative_state_cs, wrap_to_pi
from safeinit.reach.pair_system import optimal_control
from safeinit.reach.value_grid import interpolate, locate_cell, prefetch_cell, value_in_cell

CONTROLLERS = ("assignment", "lowest_value", "goal_only")
ASSIGNMENT, LOWEST_VALUE, GOAL_ONLY = 0, 1, 2

ControllerParams = namedtuple("ControllerParams", [
    "controller", "speed", "max_turn_rate", "heading_gain", "levels", "keep_first",
    "prefer_positive", "table", "values", "axes", "lookup_radius"])
ControllerParams.__doc__ = """Everything one controller step needs besides the team's state (a record
for the numba functions; build it with :func:`controller_params`).

``controller`` (int code of :data:`CONTROLLERS`), ``speed`` v (m/s) and ``max_turn_rate``
w_max (rad/s) of the pair system (:func:`system_of`), ``heading_gain`` k_h (1/rad), ``levels``
float64[L] the sorted safety levels (m; the conflict threshold is their maximum),
``keep_first`` (objective order keep_first, else value_first), ``prefer_positive``
(prefer_positive_avoider), ``table`` float64[nx, ny, npsi, 4] the value grid's
:attr:`~safeinit.reach.value_grid.ValueGrid.table`, ``values`` float64[nx, ny, npsi] its
channel 0 (``V``, contiguous: the pair scan reads it alone), ``axes`` float64[9] its
:class:`~safeinit.reach.value_grid.AxesSpec` as an array, ``lookup_radius`` (m): pairs farther apart
are not looked up (:func:`conflict_radius`).

Flat on purpose: numba's parallel loop (the simulator kernel) takes a record of scalars and
arrays, but not one that holds another record."""

ControlWork = namedtuple("ControlWork", ["values", "controls", "partners", "cos_heading",
                                         "sin_heading", "cells", "fractions", "assignment"])
ControlWork.__doc__ = """Work and output arrays of one team's step: ``values[N, N]`` (filled with
``V_ij``), ``controls[N]`` (rad/s), ``partners[N]`` (int64, -1 none), ``cos_heading[N]`` and
``sin_heading[N]`` (of each flying vehicle's own heading this step, :func:`heading_trig`; the
simulator's Dubins step reuses them), ``cells[N * N, 6]`` (int64) and ``fractions[N * N, 3]``:
the grid cells of the pairs to look up, ``(i, j, ix, iy, ip, ip1)`` and ``(tx, ty, tp)``
(:func:`pair_values_seen`), and ``assignment``, the integer program's work arrays
(:class:`~safeinit.sim.assignment.AssignmentWork`: a step allocates nothing)."""


def controller_code(name: str) -> int:
    """Integer code of a controller name, as the numba functions take it."""
    if name not in CONTROLLERS:
        raise ValueError(f"controller must be one of {CONTROLLERS}, got {name!r}")
    return CONTROLLERS.index(name)


@njit(cache=True)
def goal_turn(qx, qy, th, gx, gy, speed, max_turn_rate, heading_gain):
    """Turn rate (rad/s) of the goal controller for a car at ``(qx, qy, th)`` heading to ``(gx, gy)``.

    ``w = w_max * sat(k_h * wrap(bearing - th))``.  A Dubins car cannot reach a point inside its
    minimum turning circle (radius ``v / w_max``) on the side it turns to: turning would circle
    the goal for ever, so it flies straight until the goal is outside that circle.
    """
    return goal_turn_cs(qx, qy, th, np.cos(th), np.sin(th), gx, gy,
                        (speed, max_turn_rate, heading_gain))


@njit(cache=True, inline="always")
def goal_turn_cs(qx, qy, th, cos_th, sin_th, gx, gy, car):
    """:func:`goal_turn` given ``cos_th = cos(th)`` and ``sin_th = sin(th)`` (:func:`heading_trig`);
    ``car`` the tuple ``(speed, max_turn_rate, heading_gain)``."""
    speed, max_turn_rate, heading_gain = car
    bearing = np.arctan2(gy - qy, gx - qx)
    error = wrap_to_pi(bearing - th)
    command = heading_gain * error
    if command > 1.0:
        command = 1.0
    elif command < -1.0:
        command = -1.0
    w = max_turn_rate * command
    if w == 0.0:
        return 0.0
    radius = speed / max_turn_rate
    side = 1.0 if w > 0.0 else -1.0  # +1: turning left (counter-clockwise)
    cx = qx - side * radius * sin_th
    cy = qy + side * radius * cos_th
    if (gx - cx) ** 2 + (gy - cy) ** 2 < radius * radius:
        return 0.0
    return w


@njit(cache=True, inline="always")
def heading_trig(states, flying, cos_heading, sin_heading):
    """``cos_heading[i] = cos(th_i)``, ``sin_heading[i] = sin(th_i)`` of every flying vehicle of
    ``states[N, 3]``: once per vehicle and step, for its pair lookups, its goal controller and its
    Dubins step (each used to compute them again: up to 2 (N + 1) sines and cosines per vehicle
    and step where 2 serve)."""
    for i in range(states.shape[0]):
        if flying[i]:
            cos_heading[i] = np.cos(states[i, 2])
            sin_heading[i] = np.sin(states[i, 2])


def conflict_radius(grid, thresholds) -> float:
    """Distance (m) beyond which no pair can be in conflict at any of the ``thresholds``.

    The largest ``sqrt(x^2 + y^2)`` of a grid node with ``V <= max(thresholds)``, plus one cell
    diagonal: a relative position farther away lies in a cell whose corners all have
    ``V > max(thresholds)``, and trilinear interpolation (a convex combination of the corners)
    is then above it too.  Pairs beyond it need no lookup; the controllers' decisions are the
    same as with the lookup.  ``inf`` disables the shortcut.
    """
    level = float(np.max(thresholds))
    near = (grid.values <= level).any(axis=2)
    if not near.any():
        return 0.0
    gx, gy = np.meshgrid(grid.x, grid.y, indexing="ij")
    cell_diagonal = float(np.hypot(grid.x[1] - grid.x[0], grid.y[1] - grid.y[0]))
    return float(np.hypot(gx, gy)[near].max()) + cell_diagonal


@njit(cache=True)
def system_of(params):
    """The :class:`~safeinit.reach.pair_system.PairSystem` of a :class:`ControllerParams`."""
    return pair_system.PairSystem(params.speed, params.max_turn_rate)


@njit(cache=True)
def axes_spec_of(params):
    """The value grid's :class:`~safeinit.reach.value_grid.AxesSpec` of a :class:`ControllerParams`."""
    a = params.axes
    return value_grid.AxesSpec(a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8])


@njit(cache=True)
def pair_values(states, flying, params, values, turns):
    """Fill ``values[i, j] = V_ij`` and ``turns[i, j] = w*_ij`` for every ordered flying pair.

    ``states[N, 3]``, ``flying[N]`` bool, ``params`` a :class:`ControllerParams` (its grid,
    pair system and lookup radius are used).  Pairs with a non-flying vehicle, the diagonal,
    pairs farther apart than ``params.lookup_radius`` (m, see :func:`conflict_radius`; no
    conflict possible) and pairs off the grid get ``V = +inf`` and turn 0.  ``w*_ij`` is the
    pair system's :func:`~safeinit.reach.pair_system.optimal_control` at the interpolated gradient.
    """
    n = states.shape[0]
    work = control_work(n)
    heading_trig(states, flying, work.cos_heading, work.sin_heading)
    pair_values_seen(states, states, flying, params, values, work)
    for i in range(n):
        for j in range(n):
            turns[i, j] = avoidance_turn_seen(states, states, params, values, i, j, work)


@njit(cache=True)
def lowest_value_partners(values, threshold, partners):
    """Baseline: each vehicle's lowest-value neighbour if ``V_ij <= threshold``, else ``-1``."""
    n = values.shape[0]
    for i in range(n):
        best = NONE
        best_value = np.inf
        for j in range(n):
            if j != i and values[i, j] < best_value:
                best_value = values[i, j]
                best = j
        partners[i] = best if best_value <= threshold else NONE


@njit(cache=True)
def compute_controls(params, states, goals, flying, previous, work):
    """Turn rates of one step for one team; writes ``work.controls[N]`` (rad/s) and ``work.partners[N]``.

    ``params`` a :class:`ControllerParams` (``params.controller``: 0 assignment, 1
    lowest_value, 2 goal_only).  ``states[N, 3]``, ``goals[N, 2]``, ``flying[N]`` bool,
    ``previous[N]`` last step's partners (-1 none; the assignment's memory).  ``work`` a
    :class:`ControlWork` whose ``values`` (``[N, N]``) are filled with ``V_ij``.  Vehicles that
    are not flying get control 0 and partner -1.
    """
    compute_controls_seen(params, states, states, goals, flying, previous, work)


@njit(cache=True, inline="always")
def pair_values_seen(states, observed, flying, params, values, work):
    """``values[i, j] = V_ij`` of every ordered flying pair (the rules of :func:`pair_values`),
    vehicle ``i`` at its own ``states[i]`` and the others as it sees them, ``observed[j]``
    (sensing noise, docs/method.md "Model mismatch"); ``work`` a :class:`ControlWork` whose
    ``cos_heading``, ``sin_heading`` hold those of the own headings (:func:`heading_trig`) and
    whose ``cells``, ``fractions`` it uses.

    The value alone (:func:`~safeinit.reach.value_grid.interpolate_value`'s bits): only an
    avoider needs its gradient, for one pair (:func:`avoidance_turn_seen`). Two passes: every
    pair's cell is located and prefetched, then read. A lookup misses the cache, and the misses
    of a team's pairs then overlap. Inlined into its callers (``inline="always"``: a call
    instead cost about 10% of the nominal simulator's throughput)."""
    grid_values, axes_spec = params.values, axes_spec_of(params)
    cos_heading, sin_heading = work.cos_heading, work.sin_heading
    cells, fractions = work.cells, work.fractions
    n = states.shape[0]
    radius_sq = params.lookup_radius * params.lookup_radius
    found = 0
    for i in range(n):
        for j in range(n):
            values[i, j] = np.inf
            if i == j or not flying[i] or not flying[j]:
                continue
            dx = observed[j, 0] - states[i, 0]
            dy = observed[j, 1] - states[i, 1]
            if dx * dx + dy * dy > radius_sq:
                continue
            x, y, psi = relative_state_cs(
                states[i, 0], states[i, 1], states[i, 2], cos_heading[i], sin_heading[i],
                observed[j, 0], observed[j, 1], observed[j, 2]
            )
            inside, ix, iy, ip, ip1, tx, ty, tp = locate_cell(axes_spec, x, y, psi)
            if not inside:  # off the grid: far apart, +inf
                continue
            prefetch_cell(grid_values, ix, iy, ip, ip1)
            cell = cells[found]
            cell[0], cell[1], cell[2], cell[3], cell[4], cell[5] = i, j, ix, iy, ip, ip1
            fractions[found, 0], fractions[found, 1], fractions[found, 2] = tx, ty, tp
            found += 1
    for k in range(found):
        cell = cells[k]
        values[cell[0], cell[1]] = value_in_cell(grid_values, cell[2], cell[3], cell[4], cell[5],
                                                 fractions[k, 0], fractions[k, 1],
                                                 fractions[k, 2])


@njit(cache=True, inline="always")
def avoidance_turn_seen(states, observed, params, values, i, j, work):
    """``w*_ij`` (rad/s): the pair system's :func:`~safeinit.reach.pair_system.optimal_control`
    at the interpolated gradient (:func:`pair_values_seen`'s views, ``values`` and ``work``);
    0 for a pair whose ``V_ij`` is ``+inf`` (beyond the lookup radius or off the grid: no
    gradient), which an avoider can be when its partner's ``V_ji`` is low."""
    if not values[i, j] < np.inf:
        return 0.0
    x, y, psi = relative_state_cs(
        states[i, 0], states[i, 1], states[i, 2], work.cos_heading[i], work.sin_heading[i],
        observed[j, 0], observed[j, 1], observed[j, 2]
    )
    _, p1, p2, p3 = interpolate(params.table, axes_spec_of(params), x, y, psi)
    return optimal_control(system_of(params), x, y, p1, p2, p3)


@njit(cache=True, inline="always")
def compute_controls_seen(params, states, observed, goals, flying, previous, work):
    """:func:`compute_controls` of a team whose pair values each vehicle computes from its own
    state ``states[i]`` and the others' ``observed[j]`` (:func:`pair_values_seen`); the goal
    controller steers from the own state. :func:`compute_controls` is this with
    ``observed = states``, inlined. Fills ``work.cos_heading``, ``work.sin_heading`` too."""
    values, controls, partners = work.values, work.controls, work.partners
    cos_heading, sin_heading = work.cos_heading, work.sin_heading
    controller, levels = params.controller, params.levels
    n = states.shape[0]
    heading_trig(states, flying, cos_heading, sin_heading)
    if controller == GOAL_ONLY:
        for i in range(n):
            partners[i] = NONE
    else:
        pair_values_seen(states, observed, flying, params, values, work)
        if controller == ASSIGNMENT:
            assign_avoiders_into(values, levels, previous, params.keep_first,
                                 params.prefer_positive, work.assignment)
            partners[:] = work.assignment.partner
        else:
            lowest_value_partners(values, levels.max(), partners)
    car = (params.speed, params.max_turn_rate, params.heading_gain)
    for i in range(n):
        if not flying[i]:
            controls[i] = 0.0
            partners[i] = NONE
        elif partners[i] >= 0:
            controls[i] = avoidance_turn_seen(states, observed, params, values, i,
                                              partners[i], work)
        else:
            controls[i] = goal_turn_cs(
                states[i, 0], states[i, 1], states[i, 2], cos_heading[i], sin_heading[i],
                goals[i, 0], goals[i, 1], car,
            )


def controller_params(params, table, axes_spec, lookup_radius, values=None) -> ControllerParams:
    """The :class:`ControllerParams` of ``params`` (a :class:`~safeinit.sim.simulator.SimulationParams`)
    with value-grid ``table`` and ``axes_spec`` and the lookup radius (m, :func:`conflict_radius`
    or ``inf``). ``values``: the grid's ``values`` (``table[..., 0]``, contiguous); None copies
    them out of ``table``."""
    table = np.asarray(table, dtype=np.float64)
    if values is None:
        values = table[..., 0]
    values = np.ascontiguousarray(values, dtype=np.float64)
    if table.ndim != 4 or values.shape != table.shape[:3]:
        raise ValueError(f"value grid table {table.shape} and values {values.shape} disagree: "
                         "want [nx, ny, npsi, 4] and [nx, ny, npsi]")
    return ControllerParams(
        controller_code(params.controller), float(params.speed), float(params.max_turn_rate),
        float(params.heading_gain), np.asarray(params.thresholds, dtype=np.float64),
        params.objective_order == "keep_first", bool(params.prefer_positive_avoider), table,
        values, np.array(value_grid.AxesSpec(*axes_spec), dtype=np.float64),
        float(lookup_radius))


@njit(cache=True)
def control_work(n) -> ControlWork:
    """Fresh :class:`ControlWork` arrays for a team of ``n`` vehicles."""
    return ControlWork(np.empty((n, n)), np.zeros(n), np.full(n, NONE, dtype=np.int64),
                       np.empty(n), np.empty(n), np.empty((n * n, 6), dtype=np.int64),
                       np.empty((n * n, 3)), assignment_work(n))


def team_controls(states, goals, grid, params, previous=None, flying=None, shortcut=False):
    """One step of the controller for one team, from Python (for tests and inspection).

    ``states[N, 3]``, ``goals[N, 2]``, ``grid`` a :class:`~safeinit.reach.value_grid.ValueGrid`,
    ``params`` a :class:`~safeinit.sim.simulator.SimulationParams`.  Returns
    ``(controls[N], partners[N], values[N, N])``; every pair is looked up unless ``shortcut``
    (then pairs beyond :func:`conflict_radius` get ``+inf``, as in the simulator).
    """
    states = np.ascontiguousarray(states, dtype=np.float64)
    goals = np.ascontiguousarray(goals, dtype=np.float64)
    n = states.shape[0]
    if states.shape != (n, 3) or goals.shape != (n, 2):
        raise ValueError(f"states must be [N, 3] and goals [N, 2], got {states.shape}, {goals.shape}")
    if not (np.isfinite(states).all() and np.isfinite(goals).all()):
        # a NaN state would look up V = +inf, i.e. "no conflict", and get no avoider
        raise ValueError("states and goals must be finite (a NaN would read as no conflict)")
    flying = np.ones(n, dtype=np.bool_) if flying is None else np.asarray(flying, dtype=np.bool_)
    previous = np.full(n, NONE, np.int64) if previous is None else np.asarray(previous, np.int64)
    work = control_work(n)
    record = controller_params(params, grid.table, grid.axes_spec,
                               conflict_radius(grid, params.thresholds) if shortcut else np.inf,
                               grid.values)
    compute_controls(record, states, goals, flying, previous, work)
    return work.controls, work.partners, work.values
