"""Batch simulation of teams of Dubins cars under a controller (docs/method.md section 1).

One run: ``N`` vehicles from ``initial_states[N, 3]`` to ``goals[N, 2]``.  Time advances in steps
of ``dt`` with the turn rates held over the step (zero-order hold) and the exact Dubins arc.  Each
step, for the vehicles still flying:

1. compute the controls from the current states (:func:`safeinit.sim.controller.compute_controls`;
   the assignment's memory, last step's partners, persists across steps of the run);
2. advance every flying vehicle by one exact arc;
3. mark the vehicles within ``goal_radius`` of their goal as arrived: they leave the airspace
   (no conflicts, no violations from then on);
4. count the violations among the vehicles still flying: every unordered pair at distance
   ``<= danger_radius`` is one violation (several pairs at one step are several violations).

Before the first step, step 3 and 4 are applied to the initial state (t = 0).  A run ends when
every vehicle has arrived or after ``round(t_max / dt)`` steps; vehicles still flying then are
timeouts.  A run is a success when every vehicle arrived and there was no violation; the run does
not stop at a violation.

:func:`simulate` runs the numba kernel, parallel over runs (``prange``); every run is independent
of the others, so a run's result depends neither on the batch it is in nor on the thread count.
The kernel's parameters travel as two records, :class:`~safeinit.sim.controller.ControllerParams`
and :class:`RunParams` (:func:`kernel_params`), its outputs as :class:`RunOutputs` and
:class:`Recording`.
:func:`simulate_reference` is the plain-Python path over the same per-step functions, with its
own bookkeeping, for tests.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass, fields
from typing import Mapping

import numba
import numpy as np
from numba import njit, prange

from safeinit.core.mismatch import Disturbance
from safeinit.core.seeding import disturbance_seeds
from safeinit.sim import mismatch
from safeinit.sim.assignment import NONE, OBJECTIVE_ORDERS
from safeinit.sim.controller import (CONTROLLERS, compute_controls,
                                     compute_controls_seen, conflict_radius, control_work,
                                     controller_params)
from safeinit.reach.dynamics import dubins_step, dubins_step_cs
from safeinit.reach.value_grid import AxesSpec
from safeinit.core.specs import SimulationSpec


# --------------------------------------------------------------------------------------------
# Parameters and results
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SimulationParams:
    """Everything a simulation needs besides the states, goals and value grid.

    speed (m/s), danger_radius R_c (m), max_turn_rate w_max (rad/s), goal_radius (m),
    heading_gain k_h (1/rad), dt (s), t_max (s), thresholds (safety levels of V, m),
    controller (assignment | lowest_value | goal_only), objective_order (keep_first |
    value_first), prefer_positive_avoider, disturbance (a
    :class:`~safeinit.core.mismatch.Disturbance` or None: the nominal simulation; one with
    nothing disturbed becomes None).
    """

    speed: float
    danger_radius: float
    max_turn_rate: float = 1.0
    goal_radius: float = 1.0
    heading_gain: float = 5.0
    dt: float = 0.1
    t_max: float = 40.0
    thresholds: tuple = (1.5,)
    controller: str = "assignment"
    objective_order: str = "keep_first"
    prefer_positive_avoider: bool = False
    disturbance: Disturbance | None = None

    def __post_init__(self):
        def fail(name, what):
            raise ValueError(f"SimulationParams.{name} must be {what}, got {getattr(self, name)!r}")

        for name in ("speed", "danger_radius", "max_turn_rate", "goal_radius", "heading_gain",
                     "dt", "t_max"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) \
                    or not (math.isfinite(value) and value > 0):
                fail(name, "a positive finite number")
            object.__setattr__(self, name, float(value))
        levels = tuple(sorted(float(s) for s in np.atleast_1d(self.thresholds)))
        if not levels or not all(math.isfinite(s) for s in levels):
            fail("thresholds", "one or more finite numbers")
        object.__setattr__(self, "thresholds", levels)
        if self.controller not in CONTROLLERS:
            fail("controller", f"one of {CONTROLLERS}")
        if self.objective_order not in OBJECTIVE_ORDERS:
            fail("objective_order", f"one of {OBJECTIVE_ORDERS}")
        if self.n_steps < 1:
            fail("t_max", f"at least one step of dt = {self.dt}")
        object.__setattr__(self, "prefer_positive_avoider", bool(self.prefer_positive_avoider))
        disturbance = self.disturbance
        if isinstance(disturbance, Mapping):
            disturbance = Disturbance.from_params(disturbance)
        if disturbance is not None:
            if not isinstance(disturbance, Disturbance):
                fail("disturbance", "a Disturbance or None")
            if disturbance.d_max >= self.max_turn_rate:
                fail("disturbance", f"a turn-rate bound d_max below max_turn_rate = "
                                    f"{self.max_turn_rate}")
            if disturbance.delay_steps >= self.n_steps:
                fail("disturbance", f"a delay below the {self.n_steps} steps of a run")
            if disturbance.adversarial and self.controller == "goal_only":
                fail("disturbance", "non-adversarial with goal_only (the adversary needs a grid)")
            if disturbance.is_none:
                disturbance = None
        object.__setattr__(self, "disturbance", disturbance)

    @property
    def n_steps(self) -> int:
        """Number of steps of a run that times out: ``round(t_max / dt)``."""
        return int(round(self.t_max / self.dt))

    def replace(self, **changes) -> "SimulationParams":
        """A copy with some fields changed."""
        current = {f.name: getattr(self, f.name) for f in fields(self)}
        current.update(changes)
        return SimulationParams(**current)

    @classmethod
    def from_config(cls, config: Mapping, setting_name: str, **overrides) -> "SimulationParams":
        """Parameters of setting ``settings.<setting_name>`` from a loaded ``config.yaml`` dict.

        Reads ``settings.<name>.speed/danger_radius``, ``vehicle.max_turn_rate/goal_radius/
        heading_gain``, ``simulation.dt/t_max`` and ``safety.threshold/controller/
        objective_order/prefer_positive_avoider``; ``overrides`` replace any field.
        """
        spec = SimulationSpec.from_config(config, setting_name)  # SpecError is a ValueError
        return cls(**{**{f.name: getattr(spec, f.name) for f in fields(spec)}, **overrides})

    @classmethod
    def from_spec(cls, spec) -> "SimulationParams":
        """The validated parameters of a :class:`safeinit.core.specs.SimulationSpec` (same fields)."""
        return cls(**{f.name: getattr(spec, f.name) for f in fields(spec)})


@dataclass
class SimulationResult:
    """Per-run outcomes of a batch of ``R`` runs of ``N`` vehicles (numpy arrays).

    success[R] (all arrived, no violation), violations[R], arrived[R, N],
    arrival_time[R, N] (s, nan if not arrived), timeout[R] (some vehicle still flying at t_max),
    min_distance[R] (m, smallest distance between two flying vehicles over the run, inf if never
    two flying), steps[R] (steps simulated), vehicle_steps[R] (sum over steps of the vehicles
    flying at that step).  With ``record=True`` also states[R, T+1, N, 3], controls[R, T, N]
    (rad/s), partners[R, T, N] (-1 none) and flying[R, T+1, N]; after a run ends the states stay
    put, controls are 0 and partners -1.
    """

    success: np.ndarray
    violations: np.ndarray
    arrived: np.ndarray
    arrival_time: np.ndarray
    timeout: np.ndarray
    min_distance: np.ndarray
    steps: np.ndarray
    vehicle_steps: np.ndarray
    states: np.ndarray | None = None
    controls: np.ndarray | None = None
    partners: np.ndarray | None = None
    flying: np.ndarray | None = None

    def select(self, index) -> "SimulationResult":
        """The result restricted to some runs (index or boolean mask over runs)."""
        return SimulationResult(**{
            f.name: None if getattr(self, f.name) is None else getattr(self, f.name)[index]
            for f in fields(self)
        })


# --------------------------------------------------------------------------------------------
# Kernel records
# --------------------------------------------------------------------------------------------
RunParams = namedtuple("RunParams", ["danger_radius", "goal_radius", "dt", "n_steps", "record"])
RunParams.__doc__ = """The run loop's parameters besides the controller's (built by
:func:`kernel_params`): ``danger_radius`` R_c (m), ``goal_radius`` (m), ``dt`` (s),
``n_steps`` (int, steps of a run that times out) and ``record`` (fill the :class:`Recording`).
The speed is the controller's (:class:`~safeinit.sim.controller.ControllerParams`)."""

RunOutputs = namedtuple("RunOutputs", ["violations", "min_distance", "steps", "vehicle_steps",
                                       "arrived", "arrival_time"])
RunOutputs.__doc__ = """Per-run output arrays of a batch of R runs of N vehicles: ``violations[R]``,
``min_distance[R]`` (m), ``steps[R]``, ``vehicle_steps[R]`` (int64), ``arrived[R, N]`` (bool),
``arrival_time[R, N]`` (s)."""

Recording = namedtuple("Recording", ["states", "controls", "partners", "flying"])
Recording.__doc__ = """Recorded trajectories: ``states[.., T+1, N, 3]``, ``controls[.., T, N]``
(rad/s), ``partners[.., T, N]`` (int64), ``flying[.., T+1, N]`` (bool); for the whole batch
(leading axis R, or one dummy row without recording) or, inside the kernel, one run's rows."""


# --------------------------------------------------------------------------------------------
# The per-run kernel
# --------------------------------------------------------------------------------------------
@njit(cache=True)
def _mark_arrivals(state, goals, flying, arrived, arrival_time, goal_radius, t):
    """Flying vehicles within ``goal_radius`` of their goal arrive at time ``t``; count flying."""
    n_flying = 0
    for i in range(state.shape[0]):
        if flying[i]:
            dx = state[i, 0] - goals[i, 0]
            dy = state[i, 1] - goals[i, 1]
            if dx * dx + dy * dy <= goal_radius * goal_radius:
                flying[i] = False
                arrived[i] = True
                arrival_time[i] = t
            else:
                n_flying += 1
    return n_flying


# A pair whose squared distance exceeds ``bound^2 (1 + _HYPOT_MARGIN)`` is farther than
# ``bound`` by far more than the rounding of either (a few 1e-16 relative): its ``hypot`` can
# neither be a violation nor a new minimum, so it is not computed (the same bits, fewer calls)
_HYPOT_MARGIN = 1e-6


@njit(cache=True)
def _count_violations(state, flying, danger_radius):
    """``(violations, min distance)`` over unordered pairs of flying vehicles at one instant;
    distances ``math.hypot`` (m), computed only for the pairs that can be a violation or the
    minimum (:data:`_HYPOT_MARGIN`)."""
    n = state.shape[0]
    count = 0
    closest = np.inf
    danger_sq = danger_radius * danger_radius * (1.0 + _HYPOT_MARGIN)
    closest_sq = np.inf
    for i in range(n):
        if not flying[i]:
            continue
        for j in range(i + 1, n):
            if not flying[j]:
                continue
            dx = state[j, 0] - state[i, 0]
            dy = state[j, 1] - state[i, 1]
            d_sq = dx * dx + dy * dy
            if d_sq > danger_sq and d_sq > closest_sq:
                continue
            d = math.hypot(dx, dy)
            if d < closest:
                closest = d
                closest_sq = d * d * (1.0 + _HYPOT_MARGIN)
            if d <= danger_radius:
                count += 1
    return count, closest


@njit(cache=True)
def _start_run(initial, arrived, arrival_time):
    """A run's start: ``(state, flying, previous partners, ControlWork)``; clears the run's
    ``arrived`` and ``arrival_time`` rows."""
    n = initial.shape[0]
    work = control_work(n)
    arrived[:] = False
    arrival_time[:] = np.nan
    return initial.copy(), np.ones(n, dtype=np.bool_), np.full(n, NONE, dtype=np.int64), work


@njit(cache=True)
def _run_one(initial, goals, control, run, arrived, arrival_time, recording):
    """Simulate one run; writes ``arrived[N]``, ``arrival_time[N]`` and, if ``run.record``, the
    run's :class:`Recording` rows.  ``control`` a :class:`~safeinit.sim.controller.ControllerParams`,
    ``run`` a :class:`RunParams`.

    Returns ``(violations, min_distance, steps, vehicle_steps)``.
    """
    rec_states, rec_controls = recording.states, recording.controls
    rec_partners, rec_flying = recording.partners, recording.flying
    speed, danger_radius, goal_radius = control.speed, run.danger_radius, run.goal_radius
    dt, n_steps, record = run.dt, run.n_steps, run.record
    n = initial.shape[0]
    state, flying, previous, work = _start_run(initial, arrived, arrival_time)
    controls, partners = work.controls, work.partners

    n_flying = _mark_arrivals(state, goals, flying, arrived, arrival_time, goal_radius, 0.0)
    violations, min_distance = _count_violations(state, flying, danger_radius)
    if record:
        rec_states[0] = state
        rec_flying[0] = flying
    steps = 0
    vehicle_steps = 0
    while steps < n_steps and n_flying > 0:
        compute_controls(control, state, goals, flying, previous, work)
        previous[:] = partners
        for i in range(n):
            if flying[i]:
                state[i, 0], state[i, 1], state[i, 2] = dubins_step_cs(
                    state[i, 0], state[i, 1], state[i, 2], work.cos_heading[i],
                    work.sin_heading[i], controls[i], speed, dt)
        vehicle_steps += n_flying
        steps += 1
        if record:
            rec_controls[steps - 1] = controls
            rec_partners[steps - 1] = partners
        n_flying = _mark_arrivals(state, goals, flying, arrived, arrival_time, goal_radius,
                                  steps * dt)
        count, closest = _count_violations(state, flying, danger_radius)
        violations += count
        min_distance = min(min_distance, closest)
        if record:
            rec_states[steps] = state
            rec_flying[steps] = flying
    if record:
        _record_rest(recording, state, steps, n_steps)
    return violations, min_distance, steps, vehicle_steps


@njit(cache=True)
def _record_rest(recording, state, steps, n_steps):
    """After a run's end at ``steps``: the vehicles stay put, nobody flies, no control."""
    for k in range(steps + 1, n_steps + 1):
        recording.states[k] = state
        recording.flying[k] = False
    for k in range(steps, n_steps):
        recording.controls[k] = 0.0
        recording.partners[k] = NONE


@njit(cache=True)
def _run_one_disturbed(initial, goals, control, run, dist, r, outputs, recording):
    """:func:`_run_one` under the model mismatch ``dist`` (a
    :class:`~safeinit.sim.mismatch.DisturbanceParams`) with run ``r``'s seed ``dist.seeds[r]``;
    writes row ``r`` of ``outputs`` (a :class:`RunOutputs`).  Each step: the controller's view
    (sensing noise), its commands from that view, the commands ``delay_steps`` late (zero turn
    before the first arrives), plus the turn disturbance, flown at each vehicle's own speed;
    ``recording.controls`` holds the applied turns."""
    seed, k_delay, n_steps, dt = dist.seeds[r], dist.delay_steps, run.n_steps, run.dt
    arrived, arrival_time = outputs.arrived[r], outputs.arrival_time[r]
    n = initial.shape[0]
    state, flying, previous, work = _start_run(initial, arrived, arrival_time)
    controls, partners = work.controls, work.partners
    observed = initial.copy()
    speeds = np.empty(n)
    mismatch.vehicle_speeds(seed, dist, control.speed, speeds)
    latent = np.zeros(n)
    mismatch.start_ou(seed, dist, latent)
    turn_noise = np.zeros(n)
    history = np.zeros((k_delay + 1, n))
    applied = np.zeros(n)
    sensing = dist.sigma_xy > 0.0 or dist.sigma_heading > 0.0

    n_flying = _mark_arrivals(state, goals, flying, arrived, arrival_time, run.goal_radius, 0.0)
    violations, min_distance = _count_violations(state, flying, run.danger_radius)
    if run.record:
        recording.states[0] = state
        recording.flying[0] = flying
    steps = 0
    vehicle_steps = 0
    while steps < n_steps and n_flying > 0:
        if sensing:
            if n_flying > 1:  # a lone vehicle reads no pair, so no view
                mismatch.observe(seed, dist, steps, state, flying, observed)
        else:
            observed[:] = state
        compute_controls_seen(control, state, observed, goals, flying, previous, work)
        previous[:] = partners
        history[steps % (k_delay + 1)] = controls
        mismatch.turn_disturbance(seed, dist, control, steps, state, flying, latent, turn_noise)
        for i in range(n):
            applied[i] = 0.0
            if flying[i]:
                if steps >= k_delay:
                    applied[i] = history[(steps - k_delay) % (k_delay + 1), i]
                applied[i] += turn_noise[i]
                state[i, 0], state[i, 1], state[i, 2] = dubins_step_cs(
                    state[i, 0], state[i, 1], state[i, 2], work.cos_heading[i],
                    work.sin_heading[i], applied[i], speeds[i], dt)
        vehicle_steps += n_flying
        steps += 1
        if run.record:
            recording.controls[steps - 1] = applied
            recording.partners[steps - 1] = partners
        n_flying = _mark_arrivals(state, goals, flying, arrived, arrival_time, run.goal_radius,
                                  steps * dt)
        count, closest = _count_violations(state, flying, run.danger_radius)
        violations += count
        min_distance = min(min_distance, closest)
        if run.record:
            recording.states[steps] = state
            recording.flying[steps] = flying
    if run.record:
        _record_rest(recording, state, steps, n_steps)
    outputs.violations[r] = violations
    outputs.min_distance[r] = min_distance
    outputs.steps[r] = steps
    outputs.vehicle_steps[r] = vehicle_steps


@njit(parallel=True, cache=True)
def _simulate_kernel(initial_states, goals, control, run, outputs, recording):
    """All runs in parallel; every run only reads its inputs and writes its own output rows.

    ``initial_states[R, N, 3]``, ``goals[R, N, 2]``, ``control`` a
    :class:`~safeinit.sim.controller.ControllerParams`, ``run`` a :class:`RunParams`, ``outputs`` a
    :class:`RunOutputs`, ``recording`` a :class:`Recording` (R rows if ``run.record``, else one
    dummy row).
    """
    violations, min_distance = outputs.violations, outputs.min_distance
    steps, vehicle_steps = outputs.steps, outputs.vehicle_steps
    arrived, arrival_time = outputs.arrived, outputs.arrival_time
    rec_states, rec_controls = recording.states, recording.controls
    rec_partners, rec_flying = recording.partners, recording.flying
    record = run.record
    for r in prange(initial_states.shape[0]):
        # without recording the record arrays are one dummy row (explicit int64: prange index
        # and literal would otherwise unify to float)
        k = np.int64(r) if record else np.int64(0)
        v, d, s, vs = _run_one(
            initial_states[r], goals[r], control, run, arrived[r], arrival_time[r],
            Recording(rec_states[k], rec_controls[k], rec_partners[k], rec_flying[k]))
        violations[r] = v
        min_distance[r] = d
        steps[r] = s
        vehicle_steps[r] = vs


@njit(parallel=True, cache=True)
def _simulate_disturbed_kernel(initial_states, goals, control, run, dist, outputs, recording):
    """:func:`_simulate_kernel` under the model mismatch ``dist`` (a
    :class:`~safeinit.sim.mismatch.DisturbanceParams`, one seed per run); every run only reads
    its inputs and seed and writes its own output rows."""
    rec_states, rec_controls = recording.states, recording.controls
    rec_partners, rec_flying = recording.partners, recording.flying
    record = run.record
    for r in prange(initial_states.shape[0]):
        k = np.int64(r) if record else np.int64(0)
        _run_one_disturbed(
            initial_states[r], goals[r], control, run, dist, np.int64(r), outputs,
            Recording(rec_states[k], rec_controls[k], rec_partners[k], rec_flying[k]))


# --------------------------------------------------------------------------------------------
# Python interface
# --------------------------------------------------------------------------------------------
def _validate_inputs(initial_states, goals, grid, params):
    if not isinstance(params, SimulationParams):
        raise ValueError(f"params must be a SimulationParams, got {type(params).__name__}")
    states = np.asarray(initial_states, dtype=np.float64)
    goals = np.asarray(goals, dtype=np.float64)
    if states.ndim != 3 or states.shape[2] != 3:
        raise ValueError(f"initial_states must have shape [R, N, 3], got {states.shape}")
    if goals.shape != states.shape[:2] + (2,):
        raise ValueError(f"goals must have shape [R, N, 2] = {states.shape[:2] + (2,)}, got {goals.shape}")
    if states.shape[0] == 0 or states.shape[1] == 0:
        raise ValueError(f"need at least one run and one vehicle, got shape {states.shape}")
    if not np.isfinite(states).all():
        raise ValueError("initial_states must be finite (found NaN or inf)")
    if not np.isfinite(goals).all():
        raise ValueError("goals must be finite (found NaN or inf)")
    if params.controller != "goal_only":
        if grid is None or not hasattr(grid, "table") or not hasattr(grid, "axes_spec"):
            raise ValueError(f"controller {params.controller!r} needs a ValueGrid, got {grid!r}")
        for key, want in (("speed", params.speed), ("danger_radius", params.danger_radius),
                          ("max_turn_rate", params.max_turn_rate)):
            have = grid.metadata.get(key)
            if have is not None and not math.isclose(float(have), want):
                raise ValueError(f"value grid was solved for {key}={have}, params say {want}")
    return np.ascontiguousarray(states), np.ascontiguousarray(goals)


def _allocate(n_runs, n, n_steps, record):
    """Output arrays; without ``record`` the record arrays are a single dummy row."""
    rows = n_runs if record else 1
    steps = n_steps if record else 0
    return dict(
        violations=np.zeros(n_runs, dtype=np.int64),
        min_distance=np.full(n_runs, np.inf),
        steps=np.zeros(n_runs, dtype=np.int64),
        vehicle_steps=np.zeros(n_runs, dtype=np.int64),
        arrived=np.zeros((n_runs, n), dtype=np.bool_),
        arrival_time=np.full((n_runs, n), np.nan),
        states=np.zeros((rows, steps + 1, n, 3)),
        controls=np.zeros((rows, max(steps, 1), n)),
        partners=np.full((rows, max(steps, 1), n), NONE, dtype=np.int64),
        flying=np.zeros((rows, steps + 1, n), dtype=np.bool_),
    )


def _finish(out, record) -> SimulationResult:
    arrived = out["arrived"]
    timeout = ~arrived.all(axis=1)
    return SimulationResult(
        success=arrived.all(axis=1) & (out["violations"] == 0),
        violations=out["violations"],
        arrived=arrived,
        arrival_time=out["arrival_time"],
        timeout=timeout,
        min_distance=out["min_distance"],
        steps=out["steps"],
        vehicle_steps=out["vehicle_steps"],
        states=out["states"] if record else None,
        controls=out["controls"] if record else None,
        partners=out["partners"] if record else None,
        flying=out["flying"] if record else None,
    )


# goal_only needs no value grid; the kernel still takes a table of the right type
_NO_GRID_TABLE = np.zeros((2, 2, 2, 4))
_NO_GRID_AXES = AxesSpec(0.0, 0.0, -np.pi, 1.0, 1.0, np.pi, 2.0, 2.0, 2.0)


def kernel_params(grid, params, record=False):
    """``(ControllerParams, RunParams)`` of ``params`` and ``grid``, shared by the kernel and the
    reference path."""
    if grid is None or params.controller == "goal_only":
        table, values, axes_spec, lookup_radius = _NO_GRID_TABLE, None, _NO_GRID_AXES, 0.0
    else:
        # pairs farther apart cannot conflict: skipping their lookup changes no decision
        table, values, axes_spec = grid.table, grid.values, grid.axes_spec
        lookup_radius = conflict_radius(grid, params.thresholds)
    return (controller_params(params, table, axes_spec, lookup_radius, values),
            RunParams(params.danger_radius, params.goal_radius, params.dt, params.n_steps,
                      bool(record)))


def disturbance_run_seeds(params, seed, stage, setting, n, run_indices, *, per_run=1, draw=0):
    """The ``run_seeds`` of :func:`simulate` for the runs ``run_indices`` of (stage, setting, N)
    (:func:`safeinit.core.seeding.disturbance_seeds`, its ``draw``), each repeated for its
    ``per_run`` candidates (run-major); None when ``params`` has no disturbance (no seed is
    derived)."""
    if params.disturbance is None:
        return None
    return np.repeat(disturbance_seeds(seed, stage, setting, n, run_indices, draw), per_run)


def _run_seeds(params, run_seeds, n_runs):
    """The per-run seeds as uint64[R] when ``params`` has a disturbance, else None (ignored)."""
    if params.disturbance is None:
        return None
    if run_seeds is None:
        raise ValueError("params have a disturbance: pass run_seeds, one integer seed per run "
                         "(the same for every candidate of a run; safeinit.core.seeding."
                         "disturbance_seed)")
    seeds = np.asarray(run_seeds)
    if seeds.shape != (n_runs,) or not (np.issubdtype(seeds.dtype, np.integer) or n_runs == 0):
        raise ValueError(f"run_seeds must be {n_runs} integers, one per run, got {seeds.dtype} "
                         f"of shape {seeds.shape}")
    if np.issubdtype(seeds.dtype, np.signedinteger) and (seeds < 0).any():
        raise ValueError("run_seeds must be non-negative")
    return np.ascontiguousarray(seeds.astype(np.uint64))


def simulate(initial_states, goals, grid, params: SimulationParams, record: bool = False,
             threads: int | None = None, *, run_seeds=None) -> SimulationResult:
    """Simulate ``R`` independent runs of ``N`` vehicles with the numba kernel.

    ``initial_states[R, N, 3]`` (m, m, rad), ``goals[R, N, 2]`` (m), ``grid`` the pair's
    :class:`~safeinit.reach.value_grid.ValueGrid` (may be None for ``goal_only``), ``params`` a
    :class:`SimulationParams`.  ``threads`` sets numba's thread count for the call (restored
    afterwards); results never depend on it.  See the module docstring for the step.
    ``run_seeds`` (uint64[R]): each run's disturbance seed, needed when ``params.disturbance``
    is set (every draw of run ``r`` comes from ``run_seeds[r]`` alone, :mod:`safeinit.sim.mismatch`)
    and ignored otherwise: without a disturbance the nominal kernel runs, with no draw.
    """
    states, goals = _validate_inputs(initial_states, goals, grid, params)
    n_runs, n = states.shape[:2]
    seeds = _run_seeds(params, run_seeds, n_runs)
    out = _allocate(n_runs, n, params.n_steps, record)
    previous_threads = numba.get_num_threads()
    if threads is not None:
        if int(threads) < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        numba.set_num_threads(min(int(threads), numba.config.NUMBA_NUM_THREADS))
    try:
        outputs = RunOutputs(*(out[name] for name in RunOutputs._fields))
        recording = Recording(*(out[name] for name in Recording._fields))
        if seeds is None:
            _simulate_kernel(states, goals, *kernel_params(grid, params, record), outputs,
                             recording)
        else:
            _simulate_disturbed_kernel(
                states, goals, *kernel_params(grid, params, record),
                mismatch.disturbance_params(params.disturbance, params.dt, seeds), outputs,
                recording)
    finally:
        numba.set_num_threads(previous_threads)
    return _finish(out, record)


def simulate_reference(initial_states, goals, grid, params: SimulationParams,
                       record: bool = False, *, run_seeds=None) -> SimulationResult:
    """The same simulation as :func:`simulate` as a plain Python loop over runs and steps.

    It calls the Python bodies (``.py_func``) of the step functions the kernel uses
    (:func:`~safeinit.sim.controller.compute_controls`, :func:`~safeinit.reach.dynamics.dubins_step`,
    and under a disturbance those of :mod:`safeinit.sim.mismatch`) and keeps its own numpy
    bookkeeping of arrivals, violations, the actuation delay and records, so that tests can check
    the kernel run by run.  Slow: for tests only.
    """
    states0, goals_all = _validate_inputs(initial_states, goals, grid, params)
    n_runs, n = states0.shape[:2]
    seeds = _run_seeds(params, run_seeds, n_runs)
    with np.errstate(over="ignore"):  # the draws' uint64 products wrap on purpose
        return _reference_runs(states0, goals_all, grid, params, record, seeds)


def _reference_runs(states0, goals_all, grid, params, record, seeds):
    """The loop of :func:`simulate_reference`; nominal when ``seeds`` is None, else under
    ``params.disturbance`` with run ``r``'s draws from ``seeds[r]``."""
    n_runs, n = states0.shape[:2]
    n_steps, dt = params.n_steps, params.dt
    out = _allocate(n_runs, n, n_steps, record)
    control, _ = kernel_params(grid, params)
    disturbed = seeds is not None
    dist = mismatch.disturbance_params(params.disturbance, dt, seeds) if disturbed else None
    delay = dist.delay_steps if disturbed else 0
    sensing = disturbed and (dist.sigma_xy > 0 or dist.sigma_heading > 0)
    upper = np.triu(np.ones((n, n), dtype=bool), k=1)
    for r in range(n_runs):
        seed = dist.seeds[r] if disturbed else None
        state, goal = states0[r].copy(), goals_all[r]
        flying = np.ones(n, dtype=bool)
        previous = np.full(n, NONE, dtype=np.int64)
        work = control_work(n)
        speeds, latent, noise = np.full(n, params.speed), np.zeros(n), np.zeros(n)
        if disturbed:
            mismatch.vehicle_speeds.py_func(seed, dist, params.speed, speeds)
            mismatch.start_ou.py_func(seed, dist, latent)
        commands = []  # every step's commands, in order

        def arrive_and_check(t):
            at_goal = flying & (np.hypot(*(state[:, :2] - goal).T) <= params.goal_radius)
            out["arrived"][r, at_goal] = True
            out["arrival_time"][r, at_goal] = t
            flying[at_goal] = False
            both = upper & flying[:, None] & flying[None, :]
            dist_ij = np.hypot(state[:, None, 0] - state[None, :, 0],
                               state[:, None, 1] - state[None, :, 1])
            out["violations"][r] += int(np.count_nonzero(both & (dist_ij <= params.danger_radius)))
            if both.any():
                out["min_distance"][r] = min(out["min_distance"][r], float(dist_ij[both].min()))

        arrive_and_check(0.0)
        if record:
            out["states"][r, :] = state
            out["flying"][r, 0] = flying
        step = 0
        while step < n_steps and flying.any():
            observed = state.copy()
            if sensing:
                # every vehicle's view, every step: the kernel skips the arrived vehicles
                # and a lone flyer, which must change nothing
                mismatch.observe.py_func(seed, dist, step, state, np.ones(n, dtype=bool),
                                         observed)
            compute_controls_seen.py_func(control, state, observed, goal, flying, previous, work)
            previous = work.partners.copy()
            commands.append(work.controls.copy())
            applied = commands[step - delay] if step >= delay else np.zeros(n)
            if disturbed:
                mismatch.turn_disturbance.py_func(seed, dist, control, step, state, flying,
                                                  latent, noise)
                applied = np.where(flying, applied + noise, 0.0)
            out["vehicle_steps"][r] += int(flying.sum())
            for i in np.flatnonzero(flying):
                state[i] = dubins_step.py_func(state[i, 0], state[i, 1], state[i, 2], applied[i],
                                               speeds[i], dt)
            step += 1
            if record:
                out["controls"][r, step - 1] = applied
                out["partners"][r, step - 1] = work.partners
            arrive_and_check(step * dt)
            if record:
                out["states"][r, step:] = state
                out["flying"][r, step] = flying
        out["steps"][r] = step
    return _finish(out, record)
