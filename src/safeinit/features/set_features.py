"""Features of a scene for the set network: per vehicle and per ordered pair, in numba.

``docs/method.md`` ("Selectors", "Set network"). Units: metres, seconds, radians.

A scene (one candidate start set) is ``states[N, 3]`` and ``goals[N, 2]``. Every vehicle ``i``
gets :data:`VEHICLE_FEATURES` (relative to its goal and to the scene centre), every ordered pair
``(i, j)`` gets :data:`PAIR_FEATURES`: the values ``V_ij``, ``V_ji`` at the start (clipped to
``value_clip``), ``j``'s state and goal in ``i``'s body frame, their distance, and the closest
approach (distance, time) of the pair's goal-directed and heading-directed straight paths (those
of :mod:`safeinit.features.interaction`). Only relative quantities enter, so the features do not
change when the whole scene is rotated about the origin (goals with it).

:func:`set_features` returns both blocks, computed in numba chunk by chunk
(:func:`features_into`; the numpy reference is :func:`set_features_numpy`, the same bits);
:func:`set_feature_matrix` their flat concatenation ``[M, N Fv + N^2 Fe]`` (the ``X`` of
:class:`~safeinit.models.set_network.SetNetworkRanker`; the diagonal pair entries are zero and
unused), :func:`split_feature_matrix` the blocks back. The chunk kernels
(:func:`chunk_features`, ``_chunk_pair``) also feed the fused scorer of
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


SetFeatureRecord = namedtuple("SetFeatureRecord", ["speed", "value_clip", "heading_horizon",
                                                   "scene_scale"])
SetFeatureRecord.__doc__ = """The feature parameters as one numba record: speed v (m/s),
value_clip (m), heading_horizon (s), scene_scale (bool: the scale-free features)."""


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
    """``(values, axes_spec)`` of a ``ValueGrid`` for :func:`chunk_features`."""
    return np.ascontiguousarray(grid.values, dtype=np.float64), grid.axes_spec


def feature_record(params) -> SetFeatureRecord:
    """The :data:`SetFeatureRecord` of :class:`SetFeatureParams`."""
    return SetFeatureRecord(float(params.speed), float(params.value_clip),
                            float(params.heading_horizon), bool(params.scene_scale))


def vehicle_features(s, g):
    """``(vehicle[M, N, Fv], (cos th, sin th))`` of checked scenes in numpy (the reference of
    the kernel's ``_chunk_vehicles``). The bearing errors' cos/sin are those of the angle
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
    ``goals[M, N, 2]`` (module docstring; ``pair[:, i, i]`` is zero), in numba, chunk by chunk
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


# --------------------------------------------------------------------------------------------
# the kernels (the numpy reference is set_features_numpy)
# --------------------------------------------------------------------------------------------
# A chunk of ``S`` scenes is computed feature by feature with the scenes innermost (structure of
# arrays), so every loop over the scenes vectorises; each scene's numbers are still computed
# on their own, by the same operations in the same order as the numpy reference.
_X, _Y, _TH, _COS, _SIN, _GX, _GY, _GOAL_VX, _GOAL_VY, _ARRIVAL, _HEAD_VX, _HEAD_VY = range(12)
CHUNK_STATES = 12  # rows of the chunk's state table (:func:`_chunk_states`)
CHUNK_SCENES = 64  # scenes per chunk: a chunk's scratch arrays stay in the CPU's L2 cache


@njit(cache=True)
def _chunk_states(s, g, trig, start, scenes, speed, table):
    """``table[CHUNK_STATES, N, S]``: of scenes ``start .. start + scenes`` of ``s[M, N, 3]``,
    ``g[M, N, 2]`` (``trig`` their ``(cos th, sin th)`` ``[M, N]`` from numpy), every vehicle's
    position, heading and its cos/sin, goal, goal-directed velocity (m/s) and arrival time (s),
    and heading-directed velocity at ``speed``."""
    cos_th, sin_th = trig
    for i in range(s.shape[1]):
        for c in range(scenes):
            k = start + c
            x = s[k, i, 0]
            y = s[k, i, 1]
            tx = g[k, i, 0] - x
            ty = g[k, i, 1] - y
            goal_range = np.sqrt(tx * tx + ty * ty)
            d = max(goal_range, 1e-12)
            table[_X, i, c] = x
            table[_Y, i, c] = y
            table[_TH, i, c] = s[k, i, 2]
            table[_COS, i, c] = cos_th[k, i]
            table[_SIN, i, c] = sin_th[k, i]
            table[_GX, i, c] = g[k, i, 0]
            table[_GY, i, c] = g[k, i, 1]
            table[_GOAL_VX, i, c] = speed * tx / d
            table[_GOAL_VY, i, c] = speed * ty / d
            table[_ARRIVAL, i, c] = goal_range / speed
            table[_HEAD_VX, i, c] = speed * cos_th[k, i]
            table[_HEAD_VY, i, c] = speed * sin_th[k, i]


@njit(cache=True)
def _chunk_vehicles(table, scenes, scene_scale, vehicle, rho):
    """``vehicle[Fv, N, S]``: the vehicle features of the chunk in ``table``: goal range (m),
    cos/sin of the angle from the heading to the goal's direction, centre range (m), the same
    for the direction to the centre (dot and cross products over the range, no ``arctan2``);
    with ``scene_scale``, the ranges divided by ``rho[S]``, the scene scale it writes
    (:func:`_scale_free`)."""
    n = table.shape[1]
    for i in range(n):
        for c in range(scenes):
            cs = table[_COS, i, c]
            sn = table[_SIN, i, c]
            tx = table[_GX, i, c] - table[_X, i, c]
            ty = table[_GY, i, c] - table[_Y, i, c]
            goal_range = np.sqrt(tx * tx + ty * ty)
            d = max(goal_range, 1e-12)
            cx = -table[_X, i, c]
            cy = -table[_Y, i, c]
            centre_range = np.sqrt(cx * cx + cy * cy)
            e = max(centre_range, 1e-12)
            vehicle[0, i, c] = goal_range
            vehicle[1, i, c] = (tx * cs + ty * sn) / d
            vehicle[2, i, c] = (ty * cs - tx * sn) / d
            vehicle[3, i, c] = centre_range
            vehicle[4, i, c] = (cx * cs + cy * sn) / e
            vehicle[5, i, c] = (cy * cs - cx * sn) / e
    if scene_scale:
        for c in range(scenes):
            rho[c] = 0.0
        for i in range(n):
            for c in range(scenes):
                rho[c] += vehicle[_CENTRE, i, c]
        for c in range(scenes):
            rho[c] = max(rho[c] / n, MIN_SCENE_SCALE)
        for i in range(n):
            for f in _SV:
                for c in range(scenes):
                    vehicle[f, i, c] = vehicle[f, i, c] / rho[c]


@njit(cache=True)
def _chunk_values(table, scenes, grid, value_clip, values_out):
    """``values_out[N, N, S]``: ``V_ij`` of every ordered pair of the chunk (``j`` in ``i``'s
    body frame, the relative heading ``th_j - th_i``: the grid is periodic in it), clipped to
    ``value_clip`` (off the grid too). The grid reads do not vectorise; they run in their own
    loop, so nothing else waits on them."""
    values, axes_spec = grid
    n = table.shape[1]
    for i in range(n):
        for j in range(n):
            if j == i:
                continue
            for c in range(scenes):
                cs = table[_COS, i, c]
                sn = table[_SIN, i, c]
                dx = table[_X, j, c] - table[_X, i, c]
                dy = table[_Y, j, c] - table[_Y, i, c]
                rx = cs * dx + sn * dy
                ry = -sn * dx + cs * dy
                val = interpolate_value(values, axes_spec, rx, ry,
                                        table[_TH, j, c] - table[_TH, i, c])
                if not np.isfinite(val):
                    val = value_clip
                values_out[i, j, c] = min(val, value_clip)


@njit(cache=True)
def _chunk_pair(table, chunk_values, i, j, scenes, record, rho, out):
    """``out[Fe, S]``: the features of the ordered pair ``(i, j)`` (``i != j``) of the chunk:
    ``V_ij``, ``V_ji`` (from :func:`_chunk_values`), ``j``'s position, heading (cos/sin) and
    goal in ``i``'s body frame, their distance, and the closest approaches of the pair's
    goal-directed and heading-directed paths (computed from the lower index's side, as the
    numpy reference does), scaled as :func:`_scale_free` with ``record.scene_scale``. Every row is a
    slice of its own, so the loops over the scenes vectorise (indexed in place, they did not)."""
    speed, value_clip, heading_horizon, scene_scale = record
    row = lambda k, v: table[k, v, :scenes]  # noqa: E731
    ci, si, xi, yi = row(_COS, i), row(_SIN, i), row(_X, i), row(_Y, i)
    cj, sj, xj, yj, gxj, gyj = row(_COS, j), row(_SIN, j), row(_X, j), row(_Y, j), \
        row(_GX, j), row(_GY, j)
    v_ij, v_ji = chunk_values[i, j, :scenes], chunk_values[j, i, :scenes]
    o0, o1, o2, o3, o4 = out[0, :scenes], out[1, :scenes], out[2, :scenes], out[3, :scenes], \
        out[4, :scenes]
    o5, o6, o7, o8 = out[5, :scenes], out[6, :scenes], out[7, :scenes], out[8, :scenes]
    for c in range(scenes):
        cs = ci[c]
        sn = si[c]
        dx = xj[c] - xi[c]
        dy = yj[c] - yi[c]
        o0[c] = v_ij[c]
        o1[c] = v_ji[c]
        o2[c] = cs * dx + sn * dy
        o3[c] = -sn * dx + cs * dy
        o4[c] = cj[c] * cs + sj[c] * sn
        o5[c] = sj[c] * cs - cj[c] * sn
        o6[c] = np.sqrt(dx * dx + dy * dy)
        gx = gxj[c] - xi[c]
        gy = gyj[c] - yi[c]
        o7[c] = cs * gx + sn * gy
        o8[c] = -sn * gx + cs * gy
    a, b = (i, j) if i < j else (j, i)  # the unordered pair's approaches, from a's side
    xa, ya, xb, yb = row(_X, a), row(_Y, a), row(_X, b), row(_Y, b)
    arrival_a, arrival_b = row(_ARRIVAL, a), row(_ARRIVAL, b)
    ua, wa, ub, wb = row(_GOAL_VX, a), row(_GOAL_VY, a), row(_GOAL_VX, b), row(_GOAL_VY, b)
    distance, time = out[9, :scenes], out[10, :scenes]
    for c in range(scenes):  # the goal-directed paths, to the earlier arrival
        distance[c], time[c] = _approach((xa[c], ya[c]), (ua[c], wa[c]), (xb[c], yb[c]),
                                         (ub[c], wb[c]), min(arrival_a[c], arrival_b[c]))
    ua, wa, ub, wb = row(_HEAD_VX, a), row(_HEAD_VY, a), row(_HEAD_VX, b), row(_HEAD_VY, b)
    distance, time = out[11, :scenes], out[12, :scenes]
    for c in range(scenes):  # the heading-directed paths, for the heading horizon
        distance[c], time[c] = _approach((xa[c], ya[c]), (ua[c], wa[c]), (xb[c], yb[c]),
                                         (ub[c], wb[c]), heading_horizon)
    if scene_scale:
        for f in _SP:
            scaled = out[f, :scenes]
            for c in range(scenes):
                scaled[c] = scaled[c] / rho[c]
        for f in _ST:
            scaled = out[f, :scenes]
            for c in range(scenes):
                scaled[c] = scaled[c] * speed / rho[c]


@njit(cache=True)
def chunk_buffers(n, scenes):
    """The scratch arrays of one chunk of ``scenes`` scenes of ``n`` vehicles (float64): the
    state table, the vehicle features, the scene scale, the values, one pair's features."""
    return (np.empty((CHUNK_STATES, n, scenes)), np.empty((_FV, n, scenes)), np.empty(scenes),
            np.empty((n, n, scenes)), np.empty((_FE, scenes)))


@njit(cache=True)
def chunk_features(s, g, trig, start, scenes, grid, record, buffers):
    """Fill ``buffers`` (:func:`chunk_buffers`) with the states, vehicle features, scene scales
    and values of scenes ``start .. start + scenes``; then :func:`_chunk_pair` gives each
    ordered pair's features."""
    table, vehicle, rho, values, _ = buffers
    _chunk_states(s, g, trig, start, scenes, record.speed, table)
    _chunk_vehicles(table, scenes, record.scene_scale, vehicle, rho)
    _chunk_values(table, scenes, grid, record.value_clip, values)


@njit(cache=True)
def _features_kernel(s, g, trig, grid, record, vehicle, pair):
    """``vehicle[M, N, Fv]``, ``pair[M, N, N, Fe]``: the features of every scene, chunk by
    chunk (:func:`chunk_features`); ``pair[:, i, i]`` is zero."""
    m, n = s.shape[0], s.shape[1]
    buffers = chunk_buffers(n, min(CHUNK_SCENES, m))
    table, chunk_vehicle, rho, values, one = buffers
    for start in range(0, m, CHUNK_SCENES):
        scenes = min(CHUNK_SCENES, m - start)
        chunk_features(s, g, trig, start, scenes, grid, record, buffers)
        for c in range(scenes):
            for i in range(n):
                for f in range(_FV):
                    vehicle[start + c, i, f] = chunk_vehicle[f, i, c]
                for f in range(_FE):
                    pair[start + c, i, i, f] = 0.0
        for i in range(n):
            for j in range(n):
                if j == i:
                    continue
                _chunk_pair(table, values, i, j, scenes, record, rho, one)
                for c in range(scenes):
                    for f in range(_FE):
                        pair[start + c, i, j, f] = one[f, c]


def features_into(states, goals, grid, params, vehicle, pair) -> None:
    """Fill ``vehicle[M, N, Fv]`` and ``pair[M, N, N, Fe]`` (float64) with the features of
    checked scenes ``states[M, N, 3]``, ``goals[M, N, 2]`` (contiguous float64)."""
    _features_kernel(states, goals, _trig(states), _grid_record(grid), feature_record(params),
                     vehicle, pair)


def _trig(states):
    """``(cos th, sin th)`` ``[M, N]`` in numpy (the numpy reference's bits)."""
    return np.cos(states[..., 2]), np.sin(states[..., 2])
