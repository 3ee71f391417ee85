"""Interaction features of a scene: who is predicted to meet whom, invariant to relabelling and rotation.

``docs/method.md`` ("Selectors"). A scene is ``states[..., N, 3]`` (``qx, qy, th``; m, rad) and
``goals[..., N, 2]`` (m). From the pairwise value grid and two nominal motions per vehicle:

- the **goal-directed straight path**: from its start straight to its goal at speed ``v``,
  arriving after ``|goal - start| / v`` (s);
- the **heading path**: straight along its start heading at speed ``v`` for ``heading_horizon``
  seconds,

every unordered pair ``{i, j}`` gets six numbers: ``min(V_ij, V_ji)`` and ``max(V_ij, V_ji)``
(the value grid at the start, clipped to ``value_clip``; m), and for each nominal motion the
closest approach distance (m) and its time (s) while both vehicles are still on their path.
The pair block is these six numbers of every pair, the pairs sorted lexicographically (most
dangerous ``min V`` first). Every vehicle gets six numbers: the number of others it is
predicted to meet on the goal-directed paths (closest approach below ``meet_radius_factor x
R_c`` within ``meet_window`` s), the same on the heading paths, its lowest value as the
first car ``min_j V_ij``, its lowest value as the second car ``min_j V_ji``, its distance to
its goal and the absolute angle between its heading and the bearing of its goal; the vehicle
block is each of these columns sorted ascending. Three scene totals close the vector: the
number of conflict pairs (``min V <= conflict_level``, m), of pairs meeting on the goal paths
and on the heading paths.

Nothing depends on the vehicles' labels (the pair and vehicle blocks are sorted, the totals are
sums) or on a rotation of the whole scene about the origin (only relative states, distances,
times and angles enter), so the features are invariant under relabelling and under rotation by
the slot spacing with the goals rotated too (and under every rotation). The length is
``6 N (N - 1) / 2 + 6 N + 3``.

:func:`interaction_features` computes them in one numba kernel (``_features_kernel``: one pass
per scene, the pair values read with :func:`safeinit.reach.value_grid.interpolate`), with the headings'
``cos``/``sin`` and the goal bearings taken from numpy first, so it returns the same bits as the
numpy formulation :func:`interaction_features_numpy` (kept as the reference the tests compare
against).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
from numba import njit

from safeinit.reach.dynamics import relative_states, wrap_angle
from safeinit.reach.value_grid import interpolate

PAIR_COLUMNS = ("min_value", "max_value", "goal_distance", "goal_time", "heading_distance",
                "heading_time")
VEHICLE_COLUMNS = ("goal_meets", "heading_meets", "min_value_first", "min_value_second",
                   "goal_range", "goal_bearing_error")
TOTAL_COLUMNS = ("conflict_pairs", "goal_meeting_pairs", "heading_meeting_pairs")


@dataclass(frozen=True)
class InteractionParams:
    """speed v (m/s), danger_radius R_c (m), meet_radius_factor (a meeting is a closest approach
    below ``factor x R_c``), meet_window (s), heading_horizon (s), value_clip (m; off-grid values
    are +inf and become this), conflict_level (m; the controller's largest threshold ``max(safety.threshold)``)."""

    speed: float
    danger_radius: float
    meet_radius_factor: float = 1.5
    meet_window: float = 6.0
    heading_horizon: float = 3.0
    value_clip: float = 30.0
    conflict_level: float = 1.5

    @classmethod
    def from_config(cls, section: Mapping[str, Any], speed: float, danger_radius: float,
                    conflict_level: float) -> "InteractionParams":
        """From the ``selectors.interaction`` section and the setting."""
        return cls(speed=float(speed), danger_radius=float(danger_radius),
                   meet_radius_factor=float(section["meet_radius_factor"]),
                   meet_window=float(section["meet_window"]),
                   heading_horizon=float(section["heading_horizon"]),
                   value_clip=float(section["value_clip"]), conflict_level=float(conflict_level))


def n_interaction_features(n: int) -> int:
    """Length of the feature vector of an ``n``-vehicle scene."""
    return len(PAIR_COLUMNS) * n * (n - 1) // 2 + len(VEHICLE_COLUMNS) * n + len(TOTAL_COLUMNS)


def interaction_feature_names(n: int) -> list[str]:
    """Column names matching :func:`interaction_features` (``pair<k>`` is the k-th pair in the
    sorted order, ``vehicle<k>`` the k-th smallest of a column)."""
    names = [f"pair{k}_{c}" for k in range(n * (n - 1) // 2) for c in PAIR_COLUMNS]
    names += [f"vehicle{k}_{c}" for c in VEHICLE_COLUMNS for k in range(n)]
    return names + list(TOTAL_COLUMNS)


def _closest_approach(p_i, u_i, p_j, u_j, horizon):
    """Closest distance (m) and its time (s) in ``[0, horizon]`` of ``p + u t`` for two points."""
    r0 = p_j - p_i
    w = u_j - u_i
    ww = np.einsum("...k,...k->...", w, w)
    t = np.where(ww > 1e-12, -np.einsum("...k,...k->...", r0, w) / np.maximum(ww, 1e-12), 0.0)
    t = np.clip(t, 0.0, horizon)
    closest = r0 + w * t[..., None]
    return np.sqrt(np.einsum("...k,...k->...", closest, closest)), t


def _check_scene(states, goals):
    states = np.asarray(states, dtype=float)
    goals = np.asarray(goals, dtype=float)
    if states.ndim < 2 or states.shape[-1] != 3:
        raise ValueError(f"states must have shape [..., N, 3], got {states.shape}")
    if goals.shape != states.shape[:-1] + (2,):
        raise ValueError(f"goals must have shape {states.shape[:-1] + (2,)}, got {goals.shape}")
    n = states.shape[-2]
    if n < 2:
        raise ValueError(f"interaction features need N >= 2 vehicles, got {n}")
    if np.isnan(states).any() or np.isnan(goals).any():
        raise ValueError("states or goals hold NaN: a NaN position would read as V = +inf "
                         "(no conflict)")
    return states, goals


def interaction_features(states, goals, grid, params: InteractionParams) -> np.ndarray:
    """Features ``[..., n_interaction_features(N)]`` of scenes ``states[..., N, 3]``,
    ``goals[..., N, 2]`` (module docstring), with ``V`` from ``grid`` (a ``ValueGrid``); the
    numba kernel, bit-identical to :func:`interaction_features_numpy`."""
    states, goals = _check_scene(states, goals)
    n = states.shape[-2]
    lead = states.shape[:-2]
    s = np.ascontiguousarray(states.reshape((-1, n, 3)))
    g = np.ascontiguousarray(goals.reshape((-1, n, 2)))
    # the transcendental functions in numpy, as the reference computes them (numpy's and
    # numba's cos/sin/arctan2 may differ in the last bit)
    cos_th = np.cos(s[..., 2])
    sin_th = np.sin(s[..., 2])
    to_goal = g - s[..., :2]
    bearing = np.arctan2(to_goal[..., 1], to_goal[..., 0])
    out = np.empty((s.shape[0], n_interaction_features(n)))
    kernel_params = (float(params.speed), float(params.value_clip),
                     float(params.meet_radius_factor * params.danger_radius),
                     float(params.meet_window), float(params.heading_horizon),
                     float(params.conflict_level))
    _features_kernel(s, g, (cos_th, sin_th, bearing), grid.table, grid.axes_spec, kernel_params,
                     out)
    return out.reshape(lead + (out.shape[-1],))


@njit(cache=True)
def _wrap(angle):
    """:func:`safeinit.reach.dynamics.wrap_angle` of one angle (rad), the same float operations."""
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


@njit(cache=True)
def _approach(p_i, u_i, p_j, u_j, horizon):
    """:func:`_closest_approach` of one pair (positions ``p`` and velocities ``u`` as ``(x, y)``
    tuples): ``(distance m, time s)``."""
    pix, piy = p_i
    uix, uiy = u_i
    pjx, pjy = p_j
    ujx, ujy = u_j
    r0x = pjx - pix
    r0y = pjy - piy
    wx = ujx - uix
    wy = ujy - uiy
    ww = wx * wx + wy * wy
    if ww > 1e-12:
        t = -(r0x * wx + r0y * wy) / max(ww, 1e-12)
    else:
        t = 0.0
    t = min(max(t, 0.0), horizon)
    cx = r0x + wx * t
    cy = r0y + wy * t
    return np.sqrt(cx * cx + cy * cy), t


@njit(cache=True)
def _row_less(rows, a, b):
    """Row ``a`` of ``rows`` before row ``b`` lexicographically (first column the primary key)."""
    for c in range(rows.shape[1]):
        if rows[a, c] < rows[b, c]:
            return True
        if rows[a, c] > rows[b, c]:
            return False
    return False


@njit(cache=True)
def _sort_in_place(x):
    """Ascending insertion sort of a short 1-D array (the vehicle columns: N <= 12 entries)."""
    for a in range(1, x.shape[0]):
        current = x[a]
        b = a - 1
        while b >= 0 and x[b] > current:
            x[b + 1] = x[b]
            b -= 1
        x[b + 1] = current


@njit(cache=True)
def _features_kernel(s, g, trig, table, axes_spec, kernel_params, out):
    """Fill ``out[M, F]`` with the features of scenes ``s[M, N, 3]``, ``g[M, N, 2]``; ``trig`` is
    ``(cos th, sin th, bearing to the goal)`` ``[M, N]`` each, ``kernel_params`` ``(v, value_clip,
    meet_radius, meet_window, heading_horizon, conflict_level)`` (m/s, m, m, s, s, m)."""
    cos_th, sin_th, bearing = trig
    v, value_clip, meet_radius, meet_window, heading_horizon, conflict_level = kernel_params
    m, n = s.shape[0], s.shape[1]
    n_pairs = n * (n - 1) // 2
    values = np.empty((n, n))
    pair = np.empty((n_pairs, 6))
    order = np.empty(n_pairs, dtype=np.int64)
    goal_vel = np.empty((n, 2))
    head_vel = np.empty((n, 2))
    arrival = np.empty(n)
    goal_range = np.empty(n)
    vehicle = np.empty((6, n))
    goal_meets = np.empty(n)
    head_meets = np.empty(n)
    for k in range(m):
        for i in range(n):
            for j in range(n):
                if i == j:
                    values[i, j] = np.inf
                    continue
                dx = s[k, j, 0] - s[k, i, 0]
                dy = s[k, j, 1] - s[k, i, 1]
                c = cos_th[k, i]
                sn = sin_th[k, i]
                val = interpolate(table, axes_spec, c * dx + sn * dy, -sn * dx + c * dy,
                                  _wrap(s[k, j, 2] - s[k, i, 2]))[0]
                if not np.isfinite(val):
                    val = value_clip
                values[i, j] = min(val, value_clip)
        for i in range(n):
            tx = g[k, i, 0] - s[k, i, 0]
            ty = g[k, i, 1] - s[k, i, 1]
            rng = np.sqrt(tx * tx + ty * ty)
            goal_range[i] = rng
            d = max(rng, 1e-12)
            goal_vel[i, 0] = v * (tx / d)
            goal_vel[i, 1] = v * (ty / d)
            arrival[i] = rng / v
            head_vel[i, 0] = v * cos_th[k, i]
            head_vel[i, 1] = v * sin_th[k, i]
            goal_meets[i] = 0.0
            head_meets[i] = 0.0
        p = 0
        conflict = 0
        goal_pairs = 0
        head_pairs = 0
        for i in range(n):
            for j in range(i + 1, n):
                p_i, p_j = (s[k, i, 0], s[k, i, 1]), (s[k, j, 0], s[k, j, 1])
                gd, gt = _approach(p_i, (goal_vel[i, 0], goal_vel[i, 1]), p_j,
                                   (goal_vel[j, 0], goal_vel[j, 1]), min(arrival[i], arrival[j]))
                hd, ht = _approach(p_i, (head_vel[i, 0], head_vel[i, 1]), p_j,
                                   (head_vel[j, 0], head_vel[j, 1]), heading_horizon)
                vij, vji = values[i, j], values[j, i]
                pair[p, 0] = min(vij, vji)
                pair[p, 1] = max(vij, vji)
                pair[p, 2] = gd
                pair[p, 3] = gt
                pair[p, 4] = hd
                pair[p, 5] = ht
                if gd < meet_radius and gt <= meet_window:
                    goal_meets[i] += 1.0
                    goal_meets[j] += 1.0
                    goal_pairs += 1
                if hd < meet_radius:
                    head_meets[i] += 1.0
                    head_meets[j] += 1.0
                    head_pairs += 1
                if pair[p, 0] <= conflict_level:
                    conflict += 1
                p += 1
        # stable insertion sort of the pair rows (lexicographic), by index
        for a in range(n_pairs):
            order[a] = a
        for a in range(1, n_pairs):
            current = order[a]
            b = a - 1
            while b >= 0 and _row_less(pair, current, order[b]):
                order[b + 1] = order[b]
                b -= 1
            order[b + 1] = current
        for i in range(n):
            min_first = np.inf
            min_second = np.inf
            for j in range(n):
                if values[i, j] < min_first:
                    min_first = values[i, j]
                if values[j, i] < min_second:
                    min_second = values[j, i]
            vehicle[0, i] = goal_meets[i]
            vehicle[1, i] = head_meets[i]
            vehicle[2, i] = min_first
            vehicle[3, i] = min_second
            vehicle[4, i] = goal_range[i]
            vehicle[5, i] = abs(_wrap(bearing[k, i] - s[k, i, 2]))
        col = 0
        for a in range(n_pairs):
            for c in range(6):
                out[k, col] = pair[order[a], c]
                col += 1
        for c in range(6):
            _sort_in_place(vehicle[c])
            for i in range(n):
                out[k, col] = vehicle[c, i]
                col += 1
        out[k, col] = conflict
        out[k, col + 1] = goal_pairs
        out[k, col + 2] = head_pairs


def interaction_features_numpy(states, goals, grid, params: InteractionParams) -> np.ndarray:
    """The numpy formulation of :func:`interaction_features` (the reference of its kernel)."""
    states, goals = _check_scene(states, goals)
    n = states.shape[-2]
    lead = states.shape[:-2]
    s = states.reshape((-1, n, 3))
    g = goals.reshape((-1, n, 2))
    m = s.shape[0]
    v = params.speed
    # ordered-pair values V[m, i, j] at the start (i first car, j second); diagonal unused
    rel = relative_states(s[:, :, None, :], s[:, None, :, :])
    values, _ = grid.lookup(rel)
    values = np.minimum(np.where(np.isfinite(values), values, params.value_clip),
                        params.value_clip)
    # nominal motions
    pos = s[..., :2]
    to_goal = g - pos
    goal_range = np.sqrt(np.einsum("...k,...k->...", to_goal, to_goal))
    goal_dir = to_goal / np.maximum(goal_range, 1e-12)[..., None]
    goal_vel = v * goal_dir
    arrival = goal_range / v
    head_vel = v * np.stack([np.cos(s[..., 2]), np.sin(s[..., 2])], axis=-1)
    iu, ju = np.triu_indices(n, k=1)
    gd, gt = _closest_approach(pos[:, iu], goal_vel[:, iu], pos[:, ju], goal_vel[:, ju],
                               np.minimum(arrival[:, iu], arrival[:, ju]))
    hd, ht = _closest_approach(pos[:, iu], head_vel[:, iu], pos[:, ju], head_vel[:, ju],
                               params.heading_horizon)
    v_ij, v_ji = values[:, iu, ju], values[:, ju, iu]
    pair = np.stack([np.minimum(v_ij, v_ji), np.maximum(v_ij, v_ji), gd, gt, hd, ht], axis=-1)
    # sort the pairs lexicographically, first column the primary key (np.lexsort: last key primary)
    order = np.lexsort([pair[..., c] for c in range(pair.shape[-1] - 1, -1, -1)], axis=-1)
    pair = np.take_along_axis(pair, order[..., None], axis=1)
    # per vehicle
    meet_radius = params.meet_radius_factor * params.danger_radius
    goal_meet = (gd < meet_radius) & (gt <= params.meet_window)
    head_meet = hd < meet_radius
    goal_meets = np.zeros((m, n))
    head_meets = np.zeros((m, n))
    for k, (i, j) in enumerate(zip(iu, ju)):
        goal_meets[:, i] += goal_meet[:, k]
        goal_meets[:, j] += goal_meet[:, k]
        head_meets[:, i] += head_meet[:, k]
        head_meets[:, j] += head_meet[:, k]
    off_diag = np.where(np.eye(n, dtype=bool), np.inf, values)
    min_first = off_diag.min(axis=2)
    min_second = off_diag.min(axis=1)
    bearing_error = np.abs(wrap_angle(np.arctan2(to_goal[..., 1], to_goal[..., 0]) - s[..., 2]))
    vehicle = np.stack([goal_meets, head_meets, min_first, min_second, goal_range, bearing_error],
                       axis=-1)
    vehicle = np.sort(vehicle, axis=1)
    totals = np.stack([(pair[..., 0] <= params.conflict_level).sum(axis=1),
                       goal_meet.sum(axis=1), head_meet.sum(axis=1)], axis=-1).astype(float)
    out = np.concatenate([pair.reshape(m, -1), vehicle.transpose(0, 2, 1).reshape(m, -1), totals],
                         axis=1)
    return out.reshape(lead + (out.shape[-1],))
