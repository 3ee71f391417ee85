"""A linear layer for torch whose every sum runs in one fixed order, on every CPU.

``docs/method.md`` ("The same bits on every machine"). torch computes ``nn.Linear`` (forward
and backward) with MKL's ``sgemm``, which picks its code path, and so its summation order, by
the CPU it runs on (and, on processors of other vendors, ignores the reproducibility modes that
would pin it): the same training gave other weights on an AMD AVX2 machine than on an Intel
AVX-512 one. :class:`FixedOrderLinear` holds the same parameters as ``nn.Linear`` (``weight
[out, in]``, ``bias [out]``, the same ``state_dict``) but computes with numba kernels in which
every output is one sum in index order, in float32:

- forward ``y[r, o] = b[o] + x[r, 0] w[o, 0] + x[r, 1] w[o, 1] + ...`` (the bias first, then the
  inputs ``f = 0, 1, ...``; the order of :func:`safeinit.models.set_scoring._accumulate`);
- backward ``dx[r, f] = sum_o dy[r, o] w[o, f]`` (outputs in order), ``dw[o, f] = sum_r
  dy[r, o] x[r, f]`` and ``db[o] = sum_r dy[r, o]`` (rows in order).

The innermost loop of each kernel runs over independent outputs, so it vectorises (AVX2,
AVX-512, or none) without reordering any sum; numba compiles without fast-math, so no
multiply-add is fused. Everything else in training (ReLU, pooling, losses, Adam) runs in
torch's ATen kernels, pinned to the portable ``default`` capability by
:mod:`safeinit.core.portable`. No MKL or oneDNN routine is called while a safeinit network trains or
predicts (``tests/core/test_portable.py`` checks both with their verbose logs).
"""

from __future__ import annotations

import numpy as np
import torch
from numba import njit
from torch import nn


@njit(cache=True)
def _forward(x, w, b, y):
    """``y[n, m] = x[n, k] w[m, k]^T + b[m]``, each output summed bias first, then ``f`` in
    order (float32)."""
    n, k = x.shape
    m = w.shape[0]
    wt = np.ascontiguousarray(w.T)        # [k, m]: the innermost loop runs over outputs
    for r in range(n):
        yr = y[r]
        for o in range(m):
            yr[o] = b[o]
        xr = x[r]
        for f in range(k):
            a = xr[f]
            if a == 0.0:                  # ReLU zeros add nothing (the sum is unchanged)
                continue
            wf = wt[f]
            for o in range(m):
                yr[o] += a * wf[o]


@njit(cache=True)
def _backward_input(g, w, gx):
    """``gx[n, k] = g[n, m] w[m, k]``, each entry summed over ``o`` in order from 0."""
    n, m = g.shape
    k = w.shape[1]
    for r in range(n):
        gxr = gx[r]
        for f in range(k):
            gxr[f] = 0.0
        gr = g[r]
        for o in range(m):
            a = gr[o]
            if a == 0.0:
                continue
            wo = w[o]
            for f in range(k):
                gxr[f] += a * wo[f]


@njit(cache=True)
def _backward_weights(g, x, gw, gb):
    """``gw[m, k] = g[n, m]^T x[n, k]`` and ``gb[m] = sum_r g[r, m]``, summed over the rows ``r``
    in order from 0."""
    n, m = g.shape
    k = x.shape[1]
    gw[:, :] = 0.0
    gb[:] = 0.0
    for r in range(n):
        xr = x[r]
        gr = g[r]
        for o in range(m):
            a = gr[o]
            if a == 0.0:
                continue
            gb[o] += a
            gwo = gw[o]
            for f in range(k):
                gwo[f] += a * xr[f]


def _rows(tensor: torch.Tensor, width: int) -> np.ndarray:
    """A C-contiguous float32 ``[rows, width]`` numpy view (or copy) of ``tensor``."""
    return np.ascontiguousarray(tensor.detach().reshape(-1, width).numpy(), dtype=np.float32)


class _FixedOrderLinearFunction(torch.autograd.Function):

    @staticmethod
    def forward(ctx, x, weight, bias):
        k, m = weight.shape[1], weight.shape[0]
        rows = _rows(x, k)
        w = _rows(weight, k)
        y = np.empty((rows.shape[0], m), dtype=np.float32)
        _forward(rows, w, np.ascontiguousarray(bias.detach().numpy(), dtype=np.float32), y)
        ctx.save_for_backward(x, weight)
        return torch.from_numpy(y).reshape(*x.shape[:-1], m)

    @staticmethod
    def backward(ctx, grad):
        x, weight = ctx.saved_tensors
        k, m = weight.shape[1], weight.shape[0]
        g = _rows(grad, m)
        grad_x = grad_w = grad_b = None
        if ctx.needs_input_grad[0]:
            gx = np.empty((g.shape[0], k), dtype=np.float32)
            _backward_input(g, _rows(weight, k), gx)
            grad_x = torch.from_numpy(gx).reshape(x.shape)
        if ctx.needs_input_grad[1] or ctx.needs_input_grad[2]:
            gw = np.empty((m, k), dtype=np.float32)
            gb = np.empty(m, dtype=np.float32)
            _backward_weights(g, _rows(x, k), gw, gb)
            grad_w, grad_b = torch.from_numpy(gw), torch.from_numpy(gb)
        return grad_x, grad_w, grad_b


def fixed_order_linear(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    """``x[..., in] @ weight[out, in]^T + bias[out]`` (float32) with the fixed summation order of
    the module docstring, differentiable in all three arguments."""
    if x.dtype != torch.float32 or weight.dtype != torch.float32:
        raise TypeError(f"fixed_order_linear computes in float32, got {x.dtype} and "
                        f"{weight.dtype}")
    return _FixedOrderLinearFunction.apply(x, weight, bias)


class FixedOrderLinear(nn.Module):
    """``nn.Linear(in_features, out_features)`` with :func:`fixed_order_linear` as its forward
    pass: the same parameters (``weight [out, in]``, ``bias [out]``) and ``state_dict`` keys.
    Created uninitialised (``torch.empty``: torch's global generator is not touched); the owner
    initialises it from its own seeded generator, or ``load_state_dict`` fills it."""

    def __init__(self, in_features: int, out_features: int):
        super().__init__()
        self.in_features = int(in_features)
        self.out_features = int(out_features)
        self.weight = nn.Parameter(torch.empty(self.out_features, self.in_features))
        self.bias = nn.Parameter(torch.empty(self.out_features))

    def forward(self, x):
        return fixed_order_linear(x, self.weight, self.bias)

    def extra_repr(self) -> str:
        return f"in_features={self.in_features}, out_features={self.out_features}"
