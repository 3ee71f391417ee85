"""The set network's online phase in numba: its scene features and its forward pass, fused.

``docs/method.md`` ("Set network", "Online cost"). :mod:`safeinit.models.set_network` trains the
network in torch; this module scores candidates with the trained weights without torch, for
two reasons:

- **speed**: a cell of 200 runs x 10 candidates at N = 6 is 2000 scenes, 60000 ordered pairs;
  torch's small-matrix kernels (pinned to the portable ones, :mod:`safeinit.core.portable`) spent
  about 70 ms on it. Here every layer is a loop whose innermost index runs over the pairs (or
  vehicles, or scenes) of a chunk of scenes, stored feature-major, so it vectorises across
  pairs without reordering any sum;
- **the same bits everywhere**: every dot product is summed in a fixed order (input feature by
  input feature, in float32 as the network was trained) and numba compiles without fast-math, so
  no compiler or CPU reorders it, and no BLAS is involved.

:func:`compile_set_network` turns a fitted
:class:`~safeinit.models.set_network.SetNetworkRanker` into a :data:`CompiledSetNetwork` record;
:func:`scene_scores` scores scenes from their states and goals (the chunk feature kernels of
:mod:`safeinit.features.set_features`, the same float operations as its numpy reference
``set_features_numpy``, and the network fused, no feature matrix in memory), :func:`row_scores`
the rows of a flat feature matrix ``X``; both give the same bits for the same scenes, within
~1e-5 of the torch forward pass (float32 rounding in another order).

Chunk layout (``S`` scenes, ``N`` vehicles, ``Q = N - 1`` partners): vehicle ``i`` of scene
``s`` is column ``v = i S + s``, its pair with its ``q``-th partner (``j = q`` if ``q < i``,
else ``q + 1``) is column ``q (N S) + v``; so the mean and maximum over partners, and then over
vehicles, are sums of contiguous slabs.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

from safeinit.features.set_features import (CHUNK_SCENES, _chunk_pair, _grid_record, _trig,
                                            check_scenes, chunk_buffers, chunk_features,
                                            feature_record)
from safeinit.models.dense_kernels import accumulate_feature_major

CompiledSetNetwork = namedtuple("CompiledSetNetwork", [
    "vehicle_mean", "vehicle_std", "pair_mean", "pair_std",          # float32 [Fv], [Fe]
    "edge1_w", "edge1_b", "edge2_w", "edge2_b",                      # float32 [out, in], [out]
    "node1_w", "node1_b", "node2_w", "node2_b",
    "out1_w", "out1_b", "out2_w", "out2_b"])
CompiledSetNetwork.__doc__ = """A fitted set network for :func:`scene_scores` / :func:`row_scores`:
the standardisation statistics and the weights of every linear layer (float32, torch's
``[out, in]`` layout). One edge layer: ``edge2_w`` is ``[0, 0]``."""


def compile_set_network(model) -> CompiledSetNetwork:
    """The record of a fitted :class:`~safeinit.models.set_network.SetNetworkRanker`."""
    net = model.network_
    sd = {k: v.detach().cpu().numpy() for k, v in net.state_dict().items()}
    return compiled_set_network_of_state(sd, net.edge_layers)


def compiled_set_network_of_state(sd, edge_layers: int) -> CompiledSetNetwork:
    """The record of a set network's state dict ``sd`` (name -> numpy array) with
    ``edge_layers`` edge layers (1 or 2)."""
    f32 = lambda name: np.ascontiguousarray(sd[name], dtype=np.float32)  # noqa: E731
    two = int(edge_layers) == 2
    return CompiledSetNetwork(
        f32("vehicle_mean"), f32("vehicle_std"), f32("pair_mean"), f32("pair_std"),
        f32("edge1.weight"), f32("edge1.bias"),
        f32("edge2.weight") if two else np.zeros((0, 0), np.float32),
        f32("edge2.bias") if two else np.zeros(0, np.float32),
        f32("node1.weight"), f32("node1.bias"), f32("node2.weight"), f32("node2.bias"),
        f32("out1.weight"), f32("out1.bias"), f32("out2.weight"), f32("out2.bias"))


def probabilities(scores) -> np.ndarray:
    """``[n, 2]`` ``(1 - p, p)``, ``p = sigmoid(scores)``."""
    p = 1.0 / (1.0 + np.exp(-np.asarray(scores, dtype=float)))
    return np.stack([1.0 - p, p], axis=1)


def success_probability(model, states, goals, grid, params, threads: int = 1) -> np.ndarray:
    """``p[M]``, the predicted success probability of scenes (the selector's score) of a set
    network (anything with ``scene_decision_function``): ``predict_proba(set_feature_matrix(
    ...))[:, 1]`` without the feature matrix."""
    scores = model.scene_decision_function(states, goals, grid, params, threads)
    return probabilities(scores)[:, 1]


# --------------------------------------------------------------------------------------------
# the network on a chunk (feature-major columns)
# --------------------------------------------------------------------------------------------
@njit(cache=True)
def _dense(w, b, x, y, cols):
    """``y[:, :cols] = relu(w @ x[:, :cols] + b)`` (float32, in the order of
    :func:`~safeinit.models.dense_kernels.accumulate_feature_major`)."""
    accumulate_feature_major(w, b, x, y, cols, True)


@njit(cache=True)
def _pool(x, y, offset, parts, cols):
    """Mean and maximum of ``parts`` slabs: ``y[offset + o, c]`` the mean and
    ``y[offset + F + o, c]`` the maximum over ``q`` of ``x[o, q cols + c]`` (``F`` rows of x),
    the slabs taken in order ``q = 0, 1, ...``. Overwrites the first slab of ``x``.

    Every slab is a slice of its own, so the loops over ``c`` vectorise; the running maximum
    goes back and forth between ``y``'s row and ``x``'s first slab (no longer needed), because
    ``top[c] = v if v > top[c] else top[c]`` in place compiles to a masked store, which AMD
    processors run slowly (the maximum then took 3.4 times as long)."""
    rows = x.shape[0]
    denominator = np.float32(parts)
    for o in range(rows):
        total = y[offset + o, :cols]
        top = y[offset + rows + o, :cols]
        src = x[o]
        spare = src[:cols]
        for c in range(cols):
            total[c] = spare[c]
            top[c] = spare[c]
        latest_in_top = True
        for q in range(1, parts):
            slab = src[q * cols:(q + 1) * cols]
            if latest_in_top:
                for c in range(cols):
                    value = slab[c]
                    total[c] += value
                    best = top[c]
                    spare[c] = value if value > best else best
            else:
                for c in range(cols):
                    value = slab[c]
                    total[c] += value
                    best = spare[c]
                    top[c] = value if value > best else best
            latest_in_top = not latest_in_top
        if not latest_in_top:
            for c in range(cols):
                top[c] = spare[c]
        for c in range(cols):
            total[c] = total[c] / denominator


@njit(cache=True)
def _network_chunk(net, work, n, scenes, out, start):
    """Scores of the chunk in ``work`` (``work[0]`` the pair features, ``work[1]`` the
    vehicles', standardised, placed by :func:`_scene_scores_kernel` or :func:`_place_scene`)
    into ``out[start:start + scenes]``: edge MLP, pooling over partners, vehicle MLP, pooling
    over vehicles, readout.

    The first edge layer acts on ``[e_ij, v_i, v_j]``; its vehicle parts are computed once per
    vehicle (``a_i = W_own v_i + b``, ``b_j = W_other v_j``) and added to ``W_pair e_ij``."""
    pair_in, vehicle_in, own, other, hidden, edges, node_hidden, node_out, pooled, readout, \
        node_in = work
    fe = pair_in.shape[0]
    fv = vehicle_in.shape[0]
    vehicles = n * scenes
    pairs = (n - 1) * vehicles
    w1 = net.edge1_w
    none = net.edge1_b[:0]  # no bias: accumulate onto what the rows hold
    for o in range(w1.shape[0]):
        for c in range(vehicles):
            other[o, c] = 0.0
    accumulate_feature_major(w1[:, fe:fe + fv], net.edge1_b, vehicle_in, own, vehicles, False)
    accumulate_feature_major(w1[:, fe + fv:], none, vehicle_in, other, vehicles, False)
    # a_i + b_j of every pair column, then the pair part added input by input
    for o in range(w1.shape[0]):
        for q in range(n - 1):
            for i in range(n):
                j = q if q < i else q + 1
                base = q * vehicles + i * scenes
                # slices of their own: the loop over the chunk's scenes vectorises
                row = hidden[o, base:base + scenes]
                a = own[o, i * scenes:(i + 1) * scenes]
                b = other[o, j * scenes:(j + 1) * scenes]
                for c in range(scenes):
                    row[c] = a[c] + b[c]
    accumulate_feature_major(w1[:, :fe], none, pair_in, hidden, pairs, True)
    message = hidden
    if net.edge2_w.shape[0] > 0:
        _dense(net.edge2_w, net.edge2_b, hidden, edges, pairs)
        message = edges
    # node inputs [v_i, mean_j m_ij, max_j m_ij]: the vehicle rows, then the pooled messages
    for f in range(fv):
        for c in range(vehicles):
            node_in[f, c] = vehicle_in[f, c]
    _pool(message, node_in, fv, n - 1, vehicles)
    _dense(net.node1_w, net.node1_b, node_in, node_hidden, vehicles)
    _dense(net.node2_w, net.node2_b, node_hidden, node_out, vehicles)
    _pool(node_out, pooled, 0, n, scenes)
    _dense(net.out1_w, net.out1_b, pooled, readout, scenes)
    w = net.out2_w
    for c in range(scenes):
        score = net.out2_b[0]
        for f in range(w.shape[1]):
            score += w[0, f] * readout[f, c]
        out[start + c] = score


@njit(cache=True)
def _work(net, n, scenes):
    """The work arrays of a chunk of ``scenes`` scenes of ``n`` vehicles (feature-major,
    float32): pair inputs, vehicle inputs, the first edge layer's vehicle parts (own, other),
    the edge layers, the vehicle MLP, the pooled vehicles, the readout's hidden layer and the
    node inputs."""
    fv = net.vehicle_mean.shape[0]
    fe = net.pair_mean.shape[0]
    vehicles = n * scenes
    pairs = (n - 1) * vehicles
    f4 = np.float32
    h1 = net.edge1_w.shape[0]
    message_units = (net.node1_w.shape[1] - fv) // 2
    pad = 24  # spare columns: rows that are not a multiple of 4 KiB apart (no cache aliasing)
    return (np.empty((fe, pairs + pad), f4), np.empty((fv, vehicles + pad), f4),
            np.empty((h1, vehicles + pad), f4), np.empty((h1, vehicles + pad), f4),
            np.empty((h1, pairs + pad), f4),
            np.empty((max(net.edge2_w.shape[0], 1), pairs + pad), f4),
            np.empty((net.node1_w.shape[0], vehicles + pad), f4),
            np.empty((net.node2_w.shape[0], vehicles + pad), f4),
            np.empty((net.out1_w.shape[1], scenes + pad), f4),
            np.empty((net.out1_w.shape[0], scenes + pad), f4),
            np.empty((fv + 2 * message_units, vehicles + pad), f4))


@njit(cache=True)
def _place_scene(vehicle, pair, net, work, column, scenes):
    """Write one scene (``vehicle[N, Fv]``, ``pair[N, N, Fe]``, float64) into the chunk's input
    columns as scene ``column`` of ``scenes``, standardised as the torch network standardises
    its inputs: ``(float32(x) - mean[f]) / std[f]`` in float32."""
    pair_in, vehicle_in = work[0], work[1]
    n, fv = vehicle.shape
    fe = pair.shape[2]
    vehicles = n * scenes
    for i in range(n):
        for f in range(fv):
            vehicle_in[f, i * scenes + column] = \
                (np.float32(vehicle[i, f]) - net.vehicle_mean[f]) / net.vehicle_std[f]
        for q in range(n - 1):
            j = q if q < i else q + 1
            c = q * vehicles + i * scenes + column
            for f in range(fe):
                pair_in[f, c] = (np.float32(pair[i, j, f]) - net.pair_mean[f]) / net.pair_std[f]


@njit(cache=True, nogil=True)
def _scene_scores_kernel(s, g, trig, grid, record, net, out):
    """``out[M]``: the scores of scenes ``s``, ``g``, chunk by chunk: the chunk's features
    (:func:`~safeinit.features.set_features.chunk_features`, one ordered pair at a time by
    ``_chunk_pair``) written as float32 into the network's input columns, then the network.
    Every column of a chunk is computed on its own, so a scene's bits do not depend on its
    chunk."""
    m, n = s.shape[0], s.shape[1]
    fv = net.vehicle_mean.shape[0]
    fe = net.pair_mean.shape[0]
    work = _work(net, n, min(CHUNK_SCENES, m))  # sized for a full chunk, reused by every chunk
    buffers = chunk_buffers(n, min(CHUNK_SCENES, m))
    table, vehicle, rho, values, one = buffers
    pair_in, vehicle_in = work[0], work[1]
    for start in range(0, m, CHUNK_SCENES):
        scenes = min(CHUNK_SCENES, m - start)
        vehicles = n * scenes
        chunk_features(s, g, trig, start, scenes, grid, record, buffers)
        for i in range(n):  # standardised as _place_scene does
            for f in range(fv):
                column = vehicle_in[f, i * scenes:(i + 1) * scenes]
                source = vehicle[f, i]
                mean, std = net.vehicle_mean[f], net.vehicle_std[f]
                for c in range(scenes):
                    column[c] = (np.float32(source[c]) - mean) / std
            for j in range(n):
                if j == i:
                    continue
                _chunk_pair(table, values, i, j, scenes, record, rho, one)
                q = j if j < i else j - 1
                base = q * vehicles + i * scenes
                for f in range(fe):
                    column = pair_in[f, base:base + scenes]
                    source = one[f]
                    mean, std = net.pair_mean[f], net.pair_std[f]
                    for c in range(scenes):
                        column[c] = (np.float32(source[c]) - mean) / std
        _network_chunk(net, work, n, scenes, out, start)


@njit(cache=True, nogil=True)
def _row_scores_kernel(X, n, net, out):
    """``out[M]``: the scores of the flat feature rows ``X[M, N Fv + N^2 Fe]``."""
    m = X.shape[0]
    fv = net.vehicle_mean.shape[0]
    fe = net.pair_mean.shape[0]
    vehicle = np.empty((n, fv))
    pair = np.empty((n, n, fe))
    work = _work(net, n, min(CHUNK_SCENES, m))
    for start in range(0, m, CHUNK_SCENES):
        scenes = min(CHUNK_SCENES, m - start)
        for column in range(scenes):
            row = X[start + column]
            for i in range(n):
                for f in range(fv):
                    vehicle[i, f] = row[i * fv + f]
                for j in range(n):
                    for f in range(fe):
                        pair[i, j, f] = row[n * fv + (i * n + j) * fe + f]
            _place_scene(vehicle, pair, net, work, column, scenes)
        _network_chunk(net, work, n, scenes, out, start)


def _in_parts(kernel, m: int, threads: int, part_args) -> None:
    """Run ``kernel(*part_args(a, b))`` on ``threads`` contiguous parts ``[a, b)`` of ``m``
    scenes, in threads (the kernels release the GIL); one part runs inline."""
    threads = max(1, min(int(threads), -(-m // CHUNK_SCENES)))
    bounds = np.linspace(0, m, threads + 1).astype(int)
    parts = [part_args(a, b) for a, b in zip(bounds[:-1], bounds[1:])]
    if threads == 1:
        kernel(*parts[0])
        return
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=threads) as pool:
        for future in [pool.submit(kernel, *args) for args in parts]:
            future.result()


def row_scores(compiled: CompiledSetNetwork, X, n: int, threads: int = 1) -> np.ndarray:
    """Scores (float64 of the float32 logits) ``[M]`` of flat set-feature rows ``X``, on
    ``threads`` threads (the same bits for any number)."""
    X = np.ascontiguousarray(X, dtype=np.float64)
    out = np.empty(X.shape[0], dtype=np.float32)
    _in_parts(_row_scores_kernel, X.shape[0], threads,
              lambda a, b: (X[a:b], int(n), compiled, out[a:b]))
    return out.astype(np.float64)


def scene_scores(compiled: CompiledSetNetwork, states, goals, grid, params,
                 threads: int = 1) -> np.ndarray:
    """Scores ``[M]`` of scenes ``states[M, N, 3]``, ``goals[M, N, 2]``: the same bits as
    :func:`row_scores` of their :func:`safeinit.features.set_features.set_feature_matrix`."""
    s, g = check_scenes(states, goals)
    trig = _trig(s)
    out = np.empty(s.shape[0], dtype=np.float32)
    grid_record, record = _grid_record(grid), feature_record(params)
    _in_parts(_scene_scores_kernel, s.shape[0], threads,
              lambda a, b: (s[a:b], g[a:b], (trig[0][a:b], trig[1][a:b]), grid_record, record,
                            compiled, out[a:b]))
    return out.astype(np.float64)
