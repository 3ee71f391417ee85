"""Features of a scene for the set network: per vehicle and per ordered pair, in numba.

``docs/method.md`` ("Selectors", "Set network"). Units: metres, seconds, radians.

A scene (one candidate start set) is ``states[N, 3]`` and ``goals[N, 2]``. Every vehicle ``i``
gets :data:`VEHICLE_FEATURES` (relative to its goal and to the scene centre), every ordered pair
``(i, j)`` gets :data:`PAIR_FEATURES`: the values ``V_ij``, ``V_ji`` at the start (clipped to
``value_clip``), ``j``'s state and goal in ``i``'s body frame, their distance, and the closest
approach (distance, time) of the pair's goal-directed and heading-directed straight paths (those
of :mod:`safeinit.features.interaction`). Only relative quantities enter, so the features do not
change when the whole scene is rotated about the origin (goals with it).

:func:`set_features` returns both blocks, one numba pass per scene (:func:`features_into`; the
numpy reference is :func:`set_features_numpy`, the same bits); :func:`set_feature_matrix` their
flat concatenation ``[M, N Fv + N^2 Fe]`` (the ``X`` of
:class:`~safeinit.models.set_network.SetNetworkRanker`; the diagonal pair entries are zero and
unused), :func:`split_feature_matrix` the blocks back. The per-scene kernels
(:func:`_scene_vehicles`, :func:`_scene_pairs`) also feed the fused scorer of
:mod:`safeinit.models.set_scoring`. No torch here.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
from numba import njit

from safeinit.features.interaction import _approach, _closest_approach
from safeinit.reach.value_grid import interpolate_value

VEHICLE_FEATURES = ("goal_range", "cos_goal_bearing_error", "sin_goal_bearing_error",
                    "centre_range", "cos_centre_bearing_error", "sin_centre_bearing_error")
PAIR_FEATURES = ("value_ij", "value_ji", "rel_x", "rel_y", "rel_cos_psi", "rel_sin_psi",
                 "distance", "goal_x", "goal_y", "goal_path_distance", "goal_path_time",
                 "heading_path_distance", "heading_path_time")
_FV, _FE = len(VEHICLE_FEATURES), len(PAIR_FEATURES)


@dataclass(frozen=True)
class SetFeatureParams:
    """speed v (m/s), danger_radius R_c (m), value_clip (m; off-grid values become this),
    heading_horizon (s; length of the heading-directed path), scene_scale (the scale-free
    features of any N: :func:`_scale_free`; off for the per-N ``set_net``)."""

    speed: float
    danger_radius: float
    value_clip: float = 30.0
    heading_horizon: float = 3.0
    scene_scale: bool = False

    @classmethod
    def from_config(cls, section: Mapping[str, Any], speed, danger_radius,
                    scene_scale: bool = False) -> "SetFeatureParams":
        """From the ``selectors.interaction`` section and the setting."""
        return cls(float(speed), float(danger_radius), float(section["value_clip"]),
                   float(section["heading_horizon"]), bool(scene_scale))


SetFeatureRecord = namedtuple("SetFeatureRecord", ["speed", "value_clip", "heading_horizon"])
SetFeatureRecord.__doc__ = """The pair-feature parameters as one numba record: speed v (m/s),
value_clip (m), heading_horizon (s)."""


def check_scenes(states, goals):
    """``(states, goals)`` as contiguous float64 ``[M, N, 3]``, ``[M, N, 2]``; ``ValueError``
    for other shapes, N < 2 or NaN (a NaN position would read as V = +inf, no conflict)."""
    s = np.ascontiguousarray(states, dtype=float)
    g = np.ascontiguousarray(goals, dtype=float)
    if s.ndim != 3 or s.shape[-1] != 3 or g.shape != s.shape[:-1] + (2,):
        raise ValueError(f"states must be [M, N, 3] and goals [M, N, 2], got {s.shape}, {g.shape}")
    if s.shape[1] < 2:
        raise ValueError(f"the set network needs N >= 2 vehicles, got {s.shape[1]}")
    if np.isnan(s).any() or np.isnan(g).any():
        raise ValueError("states or goals hold NaN: a NaN position would read as V = +inf "
                         "(no conflict)")
    return s, g


def _grid_record(grid):
    """``(values, axes_spec)`` of a ``ValueGrid`` for :func:`_scene_pairs`."""
    return np.ascontiguousarray(grid.values, dtype=np.float64), grid.axes_spec


def feature_record(params) -> SetFeatureRecord:
    """The :data:`SetFeatureRecord` of :class:`SetFeatureParams`."""
    return SetFeatureRecord(float(params.speed), float(params.value_clip),
                            float(params.heading_horizon))


def vehicle_features(s, g):
    """``(vehicle[M, N, Fv], (cos th, sin th))`` of checked scenes in numpy (the reference of
    the kernel's ``_scene_vehicles``). The bearing errors' cos/sin are those of the angle
    between the heading and the direction to the goal (to the centre), from dot and cross
    products: no ``arctan2``."""
    pos, th = s[..., :2], s[..., 2]
    c, sn = np.cos(th), np.sin(th)
    tx, ty = g[..., 0] - pos[..., 0], g[..., 1] - pos[..., 1]
    goal_range = np.sqrt(tx * tx + ty * ty)
    d = np.maximum(goal_range, 1e-12)
    cx, cy = -pos[..., 0], -pos[..., 1]
    centre_range = np.sqrt(cx * cx + cy * cy)
    e = np.maximum(centre_range, 1e-12)
    vehicle = np.stack([goal_range, (tx * c + ty * sn) / d, (ty * c - tx * sn) / d,
                        centre_range, (cx * c + cy * sn) / e, (cy * c - cx * sn) / e], axis=-1)
    return vehicle, (c, sn)


def set_features(states, goals, grid, params: SetFeatureParams):
    """``(vehicle[M, N, Fv], pair[M, N, N, Fe])`` of scenes ``states[M, N, 3]``,
    ``goals[M, N, 2]`` (module docstring; ``pair[:, i, i]`` is zero), one numba pass per scene
    (:func:`features_into`): the same bits as :func:`set_features_numpy`."""
    s, g = check_scenes(states, goals)
    m, n = s.shape[:2]
    vehicle, pair = np.empty((m, n, _FV)), np.empty((m, n, n, _FE))
    features_into(s, g, grid, params, vehicle, pair)
    return vehicle, pair


def set_features_numpy(states, goals, grid, params: SetFeatureParams):
    """:func:`set_features` in numpy (the reference the tests compare the kernel with). The
    relative heading's cos/sin come from the angle-difference identities and the value grid
    is read at ``th_j - th_i`` unwrapped (it is periodic in it)."""
    s, g = check_scenes(states, goals)
    vehicle, (cos_th, sin_th) = vehicle_features(s, g)
    m, n = s.shape[:2]
    pos, th = s[..., :2], s[..., 2]
    to_goal = g - pos
    goal_range = np.sqrt(to_goal[..., 0] * to_goal[..., 0] + to_goal[..., 1] * to_goal[..., 1])
    c, sn = cos_th[:, :, None], sin_th[:, :, None]
    cj, sj = cos_th[:, None, :], sin_th[:, None, :]
    d = pos[:, None, :, :] - pos[:, :, None, :]          # j's position from i, world frame
    rx = c * d[..., 0] + sn * d[..., 1]
    ry = -sn * d[..., 0] + c * d[..., 1]
    rel = np.stack([rx, ry, th[:, None, :] - th[:, :, None]], axis=-1)
    values, _ = grid.lookup(rel)
    values = np.minimum(np.where(np.isfinite(values), values, params.value_clip), params.value_clip)
    dg = g[:, None, :, :] - pos[:, :, None, :]          # j's goal from i, world frame
    goal_x = c * dg[..., 0] + sn * dg[..., 1]
    goal_y = -sn * dg[..., 0] + c * dg[..., 1]
    v = params.speed
    d_goal = np.maximum(goal_range, 1e-12)[..., None]
    goal_vel = v * to_goal / d_goal
    arrival = goal_range / v
    head_vel = np.stack([v * cos_th, v * sin_th], axis=-1)
    pi_, pj_ = pos[:, :, None, :], pos[:, None, :, :]
    gd, gt = _closest_approach(pi_, goal_vel[:, :, None, :], pj_, goal_vel[:, None, :, :],
                               np.minimum(arrival[:, :, None], arrival[:, None, :]))
    hd, ht = _closest_approach(pi_, head_vel[:, :, None, :], pj_, head_vel[:, None, :, :],
                               params.heading_horizon)
    # each unordered pair's approach as the kernel computes it, from the lower index's side
    upper = np.triu(np.ones((n, n), dtype=bool), 1)[None]
    gd, gt, hd, ht = (np.where(upper, x, np.swapaxes(x, 1, 2)) for x in (gd, gt, hd, ht))
    pair = np.stack([values, np.swapaxes(values, 1, 2), rx, ry, cj * c + sj * sn,
                     sj * c - cj * sn, np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]),
                     goal_x, goal_y, gd, gt, hd, ht], axis=-1)
    pair[:, np.arange(n), np.arange(n)] = 0.0
    if params.scene_scale:
        for k in range(m):
            _scale_free(vehicle[k], pair[k], params.speed)
    return vehicle, pair


def set_feature_matrix(states, goals, grid, params: SetFeatureParams) -> np.ndarray:
    """The flat features ``[M, N Fv + N^2 Fe]`` of :func:`set_features` (the estimator's X)."""
    vehicle, pair = set_features(states, goals, grid, params)
    m = vehicle.shape[0]
    return np.concatenate([vehicle.reshape(m, -1), pair.reshape(m, -1)], axis=1)


def set_feature_names(n: int) -> list[str]:
    """Column names of :func:`set_feature_matrix` for ``n`` vehicles (the registered model's
    signature): ``v<i>.<vehicle feature>``, then ``p<i>_<j>.<pair feature>`` for every ordered
    pair, the diagonal included (zero)."""
    names = [f"v{i}.{f}" for i in range(n) for f in VEHICLE_FEATURES]
    return names + [f"p{i}_{j}.{f}" for i in range(n) for j in range(n) for f in PAIR_FEATURES]


def n_vehicles_of_width(width: int) -> int:
    """The N whose flat feature width ``N Fv + N^2 Fe`` is ``width``."""
    n = int(round((-_FV + math.sqrt(_FV ** 2 + 4 * _FE * width)) / (2 * _FE)))
    if n < 2 or n * _FV + n * n * _FE != width:
        raise ValueError(f"{width} columns are not the set features of any N >= 2 "
                         f"(N Fv + N^2 Fe with Fv = {_FV}, Fe = {_FE})")
    return n



def split_feature_matrix(X: np.ndarray, n: int):
    """``(vehicle[M, N, Fv], pair[M, N, N, Fe])``: the blocks of flat rows ``X`` of
    :func:`set_feature_matrix` for ``n`` vehicles (views, no copy)."""
    m = X.shape[0]
    return X[:, :n * _FV].reshape(m, n, _FV), X[:, n * _FV:].reshape(m, n, n, _FE)


# --------------------------------------------------------------------------------------------
# the kernels (the numpy reference is set_features_numpy)
# --------------------------------------------------------------------------------------------
@njit(cache=True)
def _scene_pairs(s, g, trig, k, grid, record, motion, out):
    """Fill ``out[N, N, Fe]`` with the pair features of scene ``k`` of ``s[M, N, 3]``,
    ``g[M, N, 2]``; ``trig`` is ``(cos th, sin th)`` ``[M, N]`` (from numpy), ``grid`` the value
    grid's ``(values, axes_spec)``; ``motion[N, 5]`` is scratch for every vehicle's nominal
    motions (goal-path velocity, arrival time, heading-path velocity). ``out[i, i]`` is zero."""
    cos_th, sin_th = trig
    values, axes_spec = grid
    v, value_clip, heading_horizon = record
    n = s.shape[1]
    for i in range(n):  # goal-directed velocity (m/s) and arrival time (s)
        tx = g[k, i, 0] - s[k, i, 0]
        ty = g[k, i, 1] - s[k, i, 1]
        goal_range = np.sqrt(tx * tx + ty * ty)
        d = max(goal_range, 1e-12)
        motion[i, 0] = v * tx / d
        motion[i, 1] = v * ty / d
        motion[i, 2] = goal_range / v
        motion[i, 3] = v * cos_th[k, i]
        motion[i, 4] = v * sin_th[k, i]
    for i in range(n):
        for f in range(out.shape[2]):
            out[i, i, f] = 0.0
        c = cos_th[k, i]
        sn = sin_th[k, i]
        for j in range(n):
            if j == i:
                continue
            dx = s[k, j, 0] - s[k, i, 0]
            dy = s[k, j, 1] - s[k, i, 1]
            rx = c * dx + sn * dy
            ry = -sn * dx + c * dy
            # the relative heading th_j - th_i: the value grid is periodic in it, and its cos/sin
            # come from the angle-difference identities (no trigonometric call per pair)
            val = interpolate_value(values, axes_spec, rx, ry, s[k, j, 2] - s[k, i, 2])
            if not np.isfinite(val):
                val = value_clip
            out[i, j, 0] = min(val, value_clip)
            out[j, i, 1] = out[i, j, 0]
            out[i, j, 2] = rx
            out[i, j, 3] = ry
            out[i, j, 4] = cos_th[k, j] * c + sin_th[k, j] * sn
            out[i, j, 5] = sin_th[k, j] * c - cos_th[k, j] * sn
            out[i, j, 6] = np.sqrt(dx * dx + dy * dy)
            gx = g[k, j, 0] - s[k, i, 0]
            gy = g[k, j, 1] - s[k, i, 1]
            out[i, j, 7] = c * gx + sn * gy
            out[i, j, 8] = -sn * gx + c * gy
            if j < i:  # the closest approaches are symmetric: computed once per pair
                for f in range(9, 13):
                    out[i, j, f] = out[j, i, f]
                continue
            p_i, p_j = (s[k, i, 0], s[k, i, 1]), (s[k, j, 0], s[k, j, 1])
            gd, gt = _approach(p_i, (motion[i, 0], motion[i, 1]), p_j, (motion[j, 0], motion[j, 1]),
                               min(motion[i, 2], motion[j, 2]))
            hd, ht = _approach(p_i, (motion[i, 3], motion[i, 4]), p_j, (motion[j, 3], motion[j, 4]),
                               heading_horizon)
            out[i, j, 9] = gd
            out[i, j, 10] = gt
            out[i, j, 11] = hd
            out[i, j, 12] = ht


@njit(cache=True)
def _scene_vehicles(s, g, trig, k, out):
    """Fill ``out[N, Fv]`` with the vehicle features of scene ``k``: goal range (m), cos/sin of
    the angle from the heading to the goal's direction, centre range (m), the same for the
    direction to the centre (dot and cross products over the range, no ``arctan2``)."""
    cos_th, sin_th = trig
    for i in range(s.shape[1]):
        c = cos_th[k, i]
        sn = sin_th[k, i]
        tx = g[k, i, 0] - s[k, i, 0]
        ty = g[k, i, 1] - s[k, i, 1]
        goal_range = np.sqrt(tx * tx + ty * ty)
        d = max(goal_range, 1e-12)
        cx = -s[k, i, 0]
        cy = -s[k, i, 1]
        centre_range = np.sqrt(cx * cx + cy * cy)
        e = max(centre_range, 1e-12)
        out[i, 0] = goal_range
        out[i, 1] = (tx * c + ty * sn) / d
        out[i, 2] = (ty * c - tx * sn) / d
        out[i, 3] = centre_range
        out[i, 4] = (cx * c + cy * sn) / e
        out[i, 5] = (cy * c - cx * sn) / e


#: the features that grow with the team's start circle: divided by the scene scale (m, or the
#: time to fly it) when ``scene_scale`` is on; the pair interactions stay in metres
SCALED_VEHICLE_FEATURES = ("goal_range", "centre_range")
SCALED_PAIR_FEATURES = ("goal_x", "goal_y")
SCALED_PAIR_TIMES = ("goal_path_time",)
_SV = np.array([VEHICLE_FEATURES.index(f) for f in SCALED_VEHICLE_FEATURES])
_SP = np.array([PAIR_FEATURES.index(f) for f in SCALED_PAIR_FEATURES])
_ST = np.array([PAIR_FEATURES.index(f) for f in SCALED_PAIR_TIMES])
_CENTRE = VEHICLE_FEATURES.index("centre_range")
MIN_SCENE_SCALE = 1.0  # m: a scene of vehicles all at the centre is not scaled up


@njit(cache=True)
def _scale_free(vehicle, pair, speed):
    """Make one scene's features (``vehicle[N, Fv]``, ``pair[N, N, Fe]``) independent of the size
    of its start circle: with ``rho`` the mean distance of the vehicles from the centre (m, at
    least :data:`MIN_SCENE_SCALE`), the goal and centre ranges and ``j``'s goal in ``i``'s frame
    are divided by ``rho`` and the goal-path approach time by ``rho / v``. The values, relative
    states, distances and approach distances stay in metres: the danger radius and the turning
    radius do not grow with N."""
    n = vehicle.shape[0]
    rho = 0.0
    for i in range(n):
        rho += vehicle[i, _CENTRE]
    rho = max(rho / n, MIN_SCENE_SCALE)
    for i in range(n):
        for f in _SV:
            vehicle[i, f] = vehicle[i, f] / rho
        for j in range(n):
            for f in _SP:
                pair[i, j, f] = pair[i, j, f] / rho
            for f in _ST:
                pair[i, j, f] = pair[i, j, f] * speed / rho


@njit(cache=True)
def _features_kernel(s, g, trig, grid, record, scene_scale, vehicle, pair):
    """``vehicle[M, N, Fv]``, ``pair[M, N, N, Fe]``: the features of every scene."""
    motion = np.empty((s.shape[1], 5))
    for k in range(s.shape[0]):
        _scene_vehicles(s, g, trig, k, vehicle[k])
        _scene_pairs(s, g, trig, k, grid, record, motion, pair[k])
        if scene_scale:
            _scale_free(vehicle[k], pair[k], record[0])


def features_into(states, goals, grid, params, vehicle, pair) -> None:
    """Fill ``vehicle[M, N, Fv]`` and ``pair[M, N, N, Fe]`` (float64) with the features of
    checked scenes ``states[M, N, 3]``, ``goals[M, N, 2]`` (contiguous float64)."""
    _features_kernel(states, goals, _trig(states), _grid_record(grid), feature_record(params),
                     bool(params.scene_scale), vehicle, pair)


def _trig(states):
    """``(cos th, sin th)`` ``[M, N]`` in numpy (the numpy reference's bits)."""
    return np.cos(states[..., 2]), np.sin(states[..., 2])
