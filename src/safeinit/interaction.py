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
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from .dynamics import relative_states, wrap_angle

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


def interaction_features(states, goals, grid, params: InteractionParams) -> np.ndarray:
    """Features ``[..., n_interaction_features(N)]`` of scenes ``states[..., N, 3]``,
    ``goals[..., N, 2]`` (module docstring), with ``V`` from ``grid`` (a ``ValueGrid``)."""
    states = np.asarray(states, dtype=float)
    goals = np.asarray(goals, dtype=float)
    if states.ndim < 2 or states.shape[-1] != 3:
        raise ValueError(f"states must have shape [..., N, 3], got {states.shape}")
    if goals.shape != states.shape[:-1] + (2,):
        raise ValueError(f"goals must have shape {states.shape[:-1] + (2,)}, got {goals.shape}")
    n = states.shape[-2]
    if n < 2:
        raise ValueError(f"interaction features need N >= 2 vehicles, got {n}")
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
