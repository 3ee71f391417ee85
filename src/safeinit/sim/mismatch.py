"""The simulator's model mismatch, step by step (docs/method.md, "Model mismatch"): the per-run
draws and the adversary, numba functions that the disturbed kernel of
:mod:`safeinit.sim.simulator` and its reference path both call.

Every draw is a counter-based hash (splitmix64's finaliser, chained) of ``(run seed, stream,
step, vehicle)``: no generator state travels between steps, runs or threads, so a run's
disturbance depends only on its seed, never on the batch it is in, the thread count or the
candidate simulated; every candidate of a run (same seed) sees the same disturbance sequence.
Streams: :data:`TURN` (the uniform turn disturbance), :data:`OU` (the OU process's Gaussian
increments; step 0 its stationary start), :data:`SPEED` (the speed errors, step 0),
:data:`SENSE_X`, :data:`SENSE_Y`, :data:`SENSE_HEADING` (the sensing noise). A Gaussian takes
two uniforms (Box-Muller) from a stream and the next.

The model's numbers travel as :class:`DisturbanceParams` (built by :func:`disturbance_params`
from a :class:`~safeinit.core.mismatch.Disturbance`), a record of scalars and the per-run seeds.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

from safeinit.core.mismatch import TURN_MODELS
from safeinit.reach.dynamics import relative_state, wrap_to_pi
from safeinit.reach.pair_system import control_switch
from safeinit.reach.value_grid import interpolate
from safeinit.sim.controller import axes_spec_of

TURN_NONE, TURN_UNIFORM, TURN_OU = (TURN_MODELS.index(m) for m in ("none", "uniform", "ou"))
TURN, OU, SPEED, SENSE_X, SENSE_Y, SENSE_HEADING = 1, 3, 5, 7, 9, 11

DisturbanceParams = namedtuple("DisturbanceParams", [
    "seeds", "turn_model", "d_max", "ou_decay", "ou_scale", "e_max", "sigma_xy",
    "sigma_heading", "delay_steps", "adversarial"])
DisturbanceParams.__doc__ = """The disturbed kernel's model (build it with :func:`disturbance_params`):
``seeds`` uint64[R] (one per run), ``turn_model`` (int code of
:data:`~safeinit.core.mismatch.TURN_MODELS`), ``d_max`` (rad/s), ``ou_decay`` ``exp(-dt / tau)``
and ``ou_scale`` (rad/s, the stationary standard deviation ``d_max / 2``) of the OU model,
``e_max``, ``sigma_xy`` (m), ``sigma_heading`` (rad), ``delay_steps``, ``adversarial`` (bool)."""

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_UNIT = 1.0 / 9007199254740992.0  # 2^-53


@njit(cache=True)
def _mix(z):
    """splitmix64's finaliser of a uint64."""
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


@njit(cache=True)
def uniform(seed, stream, step, vehicle):
    """A uniform draw in ``(0, 1)`` keyed by ``(seed, stream, step, vehicle)`` (uint64 seed)."""
    h = _mix(seed + np.uint64(stream) * _GOLDEN)
    h = _mix(h + np.uint64(step) * _GOLDEN)
    h = _mix(h + np.uint64(vehicle) * _GOLDEN)
    return (float(h >> np.uint64(11)) + 0.5) * _UNIT


@njit(cache=True)
def normal(seed, stream, step, vehicle):
    """A standard Gaussian draw (Box-Muller of the uniforms of ``stream`` and ``stream + 1``)."""
    u1 = uniform(seed, stream, step, vehicle)
    u2 = uniform(seed, stream + 1, step, vehicle)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@njit(cache=True)
def vehicle_speeds(seed, dist, speed, speeds):
    """Fill ``speeds[N]`` (m/s): ``v (1 + e_i)``, ``e_i`` uniform on ``[-e_max, e_max]``."""
    for i in range(speeds.shape[0]):
        if dist.e_max > 0.0:
            speeds[i] = speed * (1.0 + dist.e_max * (2.0 * uniform(seed, SPEED, 0, i) - 1.0))
        else:
            speeds[i] = speed


@njit(cache=True)
def start_ou(seed, dist, latent):
    """The OU process's start ``latent[N]``: its stationary law ``N(0, ou_scale^2)``."""
    for i in range(latent.shape[0]):
        latent[i] = dist.ou_scale * normal(seed, OU, 0, i) if dist.turn_model == TURN_OU else 0.0


@njit(cache=True)
def observe(seed, dist, step, state, flying, observed):
    """The controller's view ``observed[N, 3]`` at ``step`` of the flying vehicles: ``state``
    plus Gaussian noise of ``sigma_xy`` (each coordinate) and ``sigma_heading`` (heading
    wrapped). An arrived vehicle's row is left as it was: no pair reads it, and every draw is
    keyed by its own (step, vehicle), so skipping it changes no other."""
    for i in range(state.shape[0]):
        if not flying[i]:
            continue
        observed[i, 0] = state[i, 0] + dist.sigma_xy * normal(seed, SENSE_X, step, i)
        observed[i, 1] = state[i, 1] + dist.sigma_xy * normal(seed, SENSE_Y, step, i)
        heading = state[i, 2] + dist.sigma_heading * normal(seed, SENSE_HEADING, step, i)
        observed[i, 2] = wrap_to_pi(heading)


@njit(cache=True)
def adversarial_turn(control, dist, state, flying, i):
    """The worst case of size ``d_max`` for vehicle ``i`` (rad/s): against its flying partner
    ``j`` of lowest ``V_ij`` (true states), the sign that lowers ``V_ij`` fastest, i.e. against
    the pair's switch ``p1 y - p2 x - p3`` (:func:`~safeinit.reach.pair_system.control_switch`);
    0 when no pair lies on the grid."""
    table, axes_spec = control.table, axes_spec_of(control)
    best = np.inf
    switch = 0.0
    for j in range(state.shape[0]):
        if j == i or not flying[j]:
            continue
        x, y, psi = relative_state(state[i, 0], state[i, 1], state[i, 2],
                                   state[j, 0], state[j, 1], state[j, 2])
        v, p1, p2, p3 = interpolate(table, axes_spec, x, y, psi)
        if v < best:
            best = v
            switch = control_switch(x, y, p1, p2, p3)
    if best == np.inf:
        return 0.0
    return -dist.d_max if switch >= 0.0 else dist.d_max


@njit(cache=True)
def turn_disturbance(seed, dist, control, step, state, flying, latent, out):
    """Fill ``out[N]`` with each flying vehicle's turn disturbance ``d`` (rad/s) at ``step`` and
    advance its OU process ``latent[N]`` one step: the adversary's worst case, a uniform draw on
    ``[-d_max, d_max]``, or the OU value clipped to ``d_max``; 0 for an arrived vehicle."""
    d_max = dist.d_max
    for i in range(state.shape[0]):
        if not flying[i]:
            # no turn to disturb, and an arrived vehicle's OU value is never read again: its
            # draws (keyed by step and vehicle) are skipped without changing any other
            out[i] = 0.0
        elif dist.adversarial:
            out[i] = adversarial_turn(control, dist, state, flying, i)
        elif dist.turn_model == TURN_UNIFORM:
            out[i] = d_max * (2.0 * uniform(seed, TURN, step, i) - 1.0)
        elif dist.turn_model == TURN_OU:
            out[i] = min(d_max, max(-d_max, latent[i]))
            latent[i] = dist.ou_decay * latent[i] + dist.ou_scale * math.sqrt(
                1.0 - dist.ou_decay * dist.ou_decay) * normal(seed, OU, step + 1, i)
        else:
            out[i] = 0.0


def disturbance_params(disturbance, dt, seeds) -> DisturbanceParams:
    """The :class:`DisturbanceParams` of a :class:`~safeinit.core.mismatch.Disturbance` for
    steps of ``dt`` (s) and per-run ``seeds`` (uint64[R])."""
    d = disturbance
    decay = math.exp(-dt / d.correlation_time) if d.correlation_time > 0 else 0.0
    turn_model = TURN_MODELS.index(d.turn_model) if d.d_max > 0 else TURN_NONE
    return DisturbanceParams(
        np.ascontiguousarray(seeds, dtype=np.uint64), turn_model, float(d.d_max), decay,
        0.5 * float(d.d_max), float(d.e_max), float(d.sigma_xy), float(d.sigma_heading),
        int(d.delay_steps), bool(d.adversarial and d.d_max > 0))
