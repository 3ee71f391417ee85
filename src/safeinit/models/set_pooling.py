"""The set network's edge inputs and its pooling over partners in numba, bit for bit torch's.

``docs/method.md`` ("The same bits on every machine", "Set network"). In
:class:`~safeinit.models.set_network.SetScorer` two steps around the edge MLP are many small
torch operations per batch: gathering and standardising the edge inputs ``[e_ij, v_i, v_j]``
(indexing, subtraction, division, concatenation), and pooling the messages over partners
(scattering them into ``[B, N, N, H]`` with zero self-pairs, a sum over ``j`` divided by
``N - 1``, a maximum over ``j``, the concatenation with ``v_i``) with its backward pass. This
module computes both in one kernel each, with exactly torch's float operations:

- **edge inputs** (:func:`edge_inputs`, no gradient: they are data): ``(x - mean) / std`` per
  entry in float32, as torch's broadcast subtraction and division (each exactly rounded);
- **pooling** (:func:`pool_partners`, an autograd function): the sum over ``j`` in the order of
  torch's CPU reduction over that axis (:data:`ROW_SUM_WIDTHS`: four interleaved partial sums,
  ``j = 0, 4, 8, ...`` in the first, ``j = 1, 5, ...`` in the second and so on, the last
  ``N mod 4`` terms added to the first, then the four added in order), divided by ``N - 1``;
  the maximum over ``j``, the self-pair's zero included; and torch's gradients of the two:
  ``g_mean / (N - 1)`` for every message plus ``(g_max / count) * [m_ij == max]`` (``count``
  the number of ``j``, self-pair included, at the maximum), added in float32.

torch 2.13 sums over the partner axis in that order only for some message widths: with ``H`` in
:data:`ROW_SUM_WIDTHS` and ``N <= MAX_POOLED_N`` (``tests/models/test_set_pooling.py`` checks
each against torch, forward and backward, bit for bit). For any other width or N the set
network keeps torch's operations (:func:`fused_pooling_supported`).
"""

from __future__ import annotations

import numpy as np
import torch
from numba import njit

#: message widths ``H`` whose sum over partners torch 2.13 (CPU, the portable ``default``
#: capability) computes in the interleaved order of :func:`_pool_forward`
ROW_SUM_WIDTHS = frozenset((2, 3) + tuple(range(8, 32)))
#: the largest N pooled here (at N >= 64 torch's sum adds a cascade level; tested to 15)
MAX_POOLED_N = 15


def fused_pooling_supported(n_vehicles: int, width: int) -> bool:
    """Whether :func:`pool_partners` reproduces torch's pooling of ``width``-wide messages over
    the partners of ``n_vehicles`` vehicles (module docstring)."""
    return 2 <= int(n_vehicles) <= MAX_POOLED_N and int(width) in ROW_SUM_WIDTHS


@njit(cache=True)
def _edge_inputs(vehicle, pair, rows, stats, x, v):
    """``v[b, i] = (vehicle[rows[b], i] - vm) / vs`` and, for the ordered pairs ``p`` of
    ``i != j`` (``i`` major), ``x[b, p] = [(pair[rows[b], i, j] - pm) / ps, v[b, i], v[b, j]]``,
    float32; ``stats`` is ``(vm, vs, pm, ps)``, the standardisation's means and deviations."""
    vm, vs, pm, ps = stats
    n, fv = vehicle.shape[1], vehicle.shape[2]
    fe = pair.shape[3]
    for b in range(rows.shape[0]):
        r = rows[b]
        for i in range(n):
            for f in range(fv):
                v[b, i, f] = (vehicle[r, i, f] - vm[f]) / vs[f]
        p = 0
        for i in range(n):
            for j in range(n):
                if j == i:
                    continue
                row = x[b, p]
                for f in range(fe):
                    row[f] = (pair[r, i, j, f] - pm[f]) / ps[f]
                for f in range(fv):
                    row[fe + f] = v[b, i, f]
                    row[fe + fv + f] = v[b, j, f]
                p += 1


def edge_inputs(vehicle: torch.Tensor, pair: torch.Tensor, rows: torch.Tensor, vehicle_mean,
                vehicle_std, pair_mean, pair_std):
    """``(x [B, N (N - 1), Fe + 2 Fv], v [B, N, Fv])``: the standardised edge inputs and vehicle
    features of the scenes ``rows`` of ``vehicle [M, N, Fv]`` and ``pair [M, N, N, Fe]``
    (float32 tensors; the same bits as ``(pair[rows][:, i, j] - pair_mean) / pair_std``
    concatenated with ``v[:, i]`` and ``v[:, j]``)."""
    n, fv, fe = vehicle.shape[1], vehicle.shape[2], pair.shape[3]
    b = rows.shape[0]
    if b and (int(rows.min()) < 0 or int(rows.max()) >= vehicle.shape[0]):
        raise IndexError(f"edge_inputs: rows must lie in [0, {vehicle.shape[0]}), got "
                         f"{int(rows.min())}..{int(rows.max())}")
    x = np.empty((b, n * (n - 1), fe + 2 * fv), dtype=np.float32)
    v = np.empty((b, n, fv), dtype=np.float32)
    stats = (vehicle_mean.numpy(), vehicle_std.numpy(), pair_mean.numpy(), pair_std.numpy())
    _edge_inputs(vehicle.numpy(), pair.numpy(), rows.numpy(), stats, x, v)
    return torch.from_numpy(x), torch.from_numpy(v)


@njit(cache=True)
def _pool_forward(e, v, n, out):
    """``out[b, i] = [v[b, i], sum_j m_ij / (N - 1), max_j m_ij]`` for the messages
    ``e[b, p, :]`` of the ordered pairs ``p`` (``i`` major, ``j != i``; the self-pair is a zero
    at ``j = i``), summed in torch's interleaved order (module docstring)."""
    nb, h = e.shape[0], e.shape[2]
    fv = v.shape[2]
    q = n - 1
    last = n - n % 4                  # partners j >= last go to the first partial sum
    zero = np.float32(0.0)
    div = np.float32(q)
    acc = np.empty((4, h), dtype=np.float32)
    top = np.empty(h, dtype=np.float32)
    for b in range(nb):
        for i in range(n):
            acc[:, :] = zero
            top[:] = zero                               # the self-pair's zero
            base = i * q
            for j in range(n):
                if j == i:
                    continue
                row = e[b, base + (j if j < i else j - 1)]
                k = j % 4 if j < last else 0
                a = acc[k]
                for c in range(h):
                    a[c] += row[c]
                    if row[c] > top[c]:
                        top[c] = row[c]
            o = out[b, i]
            for f in range(fv):
                o[f] = v[b, i, f]
            for c in range(h):
                # torch adds the reduction into its zero-filled output: ``0 + total``
                o[fv + c] = (zero + (((acc[0, c] + acc[1, c]) + acc[2, c]) + acc[3, c])) / div
                o[fv + h + c] = top[c]


@njit(cache=True)
def _pool_backward(grad, e, out, n, fv, ge):
    """``ge[b, p, c] = g_mean[b, i, c] / (N - 1) + (g_max[b, i, c] / count) * [m_ij == max]``
    (torch's gradients of the sum over partners divided by ``N - 1`` and of the maximum,
    module docstring), ``grad`` the gradient of :func:`_pool_forward`'s ``out``."""
    nb, h = e.shape[0], e.shape[2]
    q = n - 1
    zero, one = np.float32(0.0), np.float32(1.0)
    div = np.float32(q)
    mean_part = np.empty(h, dtype=np.float32)
    max_part = np.empty(h, dtype=np.float32)
    for b in range(nb):
        for i in range(n):
            o = out[b, i]
            g = grad[b, i]
            base = i * q
            for c in range(h):
                top = o[fv + h + c]
                count = 1 if top == zero else 0         # the self-pair's zero at the maximum
                for p in range(base, base + q):
                    if e[b, p, c] == top:
                        count += 1
                mean_part[c] = g[fv + c] / div
                max_part[c] = g[fv + h + c] / np.float32(count)
            for p in range(base, base + q):
                row, gr = e[b, p], ge[b, p]
                for c in range(h):
                    mask = one if row[c] == o[fv + h + c] else zero
                    gr[c] = mean_part[c] + max_part[c] * mask


class _PoolPartners(torch.autograd.Function):

    @staticmethod
    def forward(ctx, e, v, n):
        e_np = np.ascontiguousarray(e.detach().numpy())
        b, _, h = e_np.shape
        out = np.empty((b, n, v.shape[2] + 2 * h), dtype=np.float32)
        _pool_forward(e_np, np.ascontiguousarray(v.numpy()), int(n), out)
        result = torch.from_numpy(out)
        ctx.save_for_backward(e, result)
        ctx.n, ctx.fv = int(n), int(v.shape[2])
        return result

    @staticmethod
    def backward(ctx, grad):
        e, out = ctx.saved_tensors
        ge = np.empty(tuple(e.shape), dtype=np.float32)
        _pool_backward(np.ascontiguousarray(grad.numpy()), np.ascontiguousarray(e.numpy()),
                       out.numpy(), ctx.n, ctx.fv, ge)
        return torch.from_numpy(ge), None, None


def pool_partners(e: torch.Tensor, v: torch.Tensor, n: int) -> torch.Tensor:
    """``[B, N, Fv + 2 H]``: ``[v_i, mean_j m_ij, max_j m_ij]`` of the messages
    ``e [B, N (N - 1), H]`` (float32, ``m >= 0``, the ordered pairs ``i != j``, ``i`` major) and
    the vehicle features ``v [B, N, Fv]`` (no gradient), differentiable in ``e``; the same bits,
    forward and backward, as torch's scatter, sum / (N - 1), amax and concatenation, where
    :func:`fused_pooling_supported`."""
    if e.dtype != torch.float32 or v.dtype != torch.float32:
        raise TypeError(f"pool_partners computes in float32, got {e.dtype} and {v.dtype}")
    return _PoolPartners.apply(e, v, int(n))
