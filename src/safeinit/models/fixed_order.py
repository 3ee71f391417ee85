"""A linear layer for torch whose every sum runs in one fixed order, on every CPU.

``docs/method.md`` ("The same bits on every machine"). torch computes ``nn.Linear`` (forward
and backward) with MKL's ``sgemm``, which picks its code path, and so its summation order, by
the CPU it runs on (and, on processors of other vendors, ignores the reproducibility modes that
would pin it): the same training gave other weights on an AMD AVX2 machine than on an Intel
AVX-512 one. :class:`FixedOrderLinear` holds the same parameters as ``nn.Linear`` (``weight
[out, in]``, ``bias [out]``, the same ``state_dict``) but computes with numba kernels in which
every output is one sum in index order, in float32:

- forward ``y[r, o] = b[o] + x[r, 0] w[o, 0] + x[r, 1] w[o, 1] + ...`` (the bias first, then the
  inputs ``f = 0, 1, ...``; :func:`safeinit.models.dense_kernels.accumulate_feature_major`);
- backward ``dx[r, f] = sum_o dy[r, o] w[o, f]`` (outputs in order), ``dw[o, f] = sum_r
  dy[r, o] x[r, f]`` and ``db[o] = sum_r dy[r, o]`` (rows in order).

The innermost loop of each kernel runs over independent outputs, so it vectorises (AVX2,
AVX-512, or none) without reordering any sum; numba compiles without fast-math, so no
multiply-add is fused. :func:`fixed_order_linear_relu` applies a ReLU in the same kernels (a
comparison: it rounds nothing, so its bits are torch's). The set network's edge inputs and
pooling run in numba too, with torch's own operations (:mod:`safeinit.models.set_pooling`);
everything else in training (the readout's pooling, losses, Adam) runs in torch's ATen kernels,
pinned to the portable ``default`` capability by :mod:`safeinit.core.portable`. No MKL or
oneDNN routine is called while a safeinit network trains or predicts
(``tests/core/test_portable.py`` checks both with their verbose logs).
"""

from __future__ import annotations

import numpy as np
import torch
from numba import njit
from torch import nn

from safeinit.models.dense_kernels import accumulate_feature_major


#: rows per tile of :func:`_forward` (its transposed tile, ``in x 256`` floats, stays in L1)
_TILE = 256


@njit(cache=True)
def _forward(x, w, b, y, relu=False):
    """``y[n, m] = x[n, k] w[m, k]^T + b[m]`` (then ``max(., 0)`` if ``relu``), each output
    summed bias first, then ``f`` in order (float32). The rows go in tiles of :data:`_TILE`,
    transposed to feature-major, through
    :func:`~safeinit.models.dense_kernels.accumulate_feature_major` (four outputs x four inputs
    per pass, vectorised across the tile's rows; no sum is reordered). Terms with a zero factor
    are added like any other: a zero term can change only the sign of a zero sum."""
    n, k = x.shape
    m = w.shape[0]
    tile = np.empty((k, _TILE), dtype=np.float32)      # the tile's rows, transposed
    out = np.empty((m, _TILE), dtype=np.float32)       # their outputs, transposed
    for r0 in range(0, n, _TILE):
        t = min(_TILE, n - r0)
        for q in range(t):
            xr = x[r0 + q]
            for f in range(k):
                tile[f, q] = xr[f]
        accumulate_feature_major(w, b, tile, out, t, relu)
        for q in range(t):
            yr = y[r0 + q]
            for o in range(m):
                yr[o] = out[o, q]


@njit(cache=True)
def _backward_input(g, w, gx):
    """``gx[n, k] = g[n, m] w[m, k]``, each entry summed over ``o`` in order from 0: the forward
    kernel with the transposed weights and a zero bias."""
    _forward(g, np.ascontiguousarray(w.T), np.zeros(w.shape[1], dtype=np.float32), gx)


@njit(cache=True)
def _backward_weights(g, x, gw, gb):
    """``gw[m, k] = g[n, m]^T x[n, k]`` and ``gb[m] = sum_r g[r, m]``, summed over the rows ``r``
    in order from 0. Four rows per pass: ``((((s + p_r) + p_r+1) + p_r+2) + p_r+3)`` rounds
    exactly as four passes would, and loads and stores each sum once instead of four times."""
    n, m = g.shape
    k = x.shape[1]
    gw[:, :] = 0.0
    gb[:] = 0.0
    r = 0
    while r + 4 <= n:
        x0, x1, x2, x3 = x[r], x[r + 1], x[r + 2], x[r + 3]
        for o in range(m):
            a0, a1, a2, a3 = g[r, o], g[r + 1, o], g[r + 2, o], g[r + 3, o]
            gb[o] = (((gb[o] + a0) + a1) + a2) + a3
            gwo = gw[o]
            for f in range(k):
                gwo[f] = (((gwo[f] + a0 * x0[f]) + a1 * x1[f]) + a2 * x2[f]) + a3 * x3[f]
        r += 4
    for r in range(r, n):
        xr = x[r]
        for o in range(m):
            a = g[r, o]
            gb[o] += a
            gwo = gw[o]
            for f in range(k):
                gwo[f] += a * xr[f]


@njit(cache=True)
def _relu_backward(g, y, out):
    """``out = g`` where the ReLU's output ``y > 0``, else 0 (torch's ``threshold_backward``)."""
    n, m = g.shape
    for r in range(n):
        for o in range(m):
            out[r, o] = 0.0 if y[r, o] <= 0.0 else g[r, o]


def _rows(tensor: torch.Tensor, width: int) -> np.ndarray:
    """A C-contiguous float32 ``[rows, width]`` numpy view (or copy) of ``tensor``."""
    return np.ascontiguousarray(tensor.detach().reshape(-1, width).numpy(), dtype=np.float32)


def _linear_forward(x, weight, bias, relu=False):
    """``y [rows, out]`` of :func:`fixed_order_linear`'s forward pass (numpy; its ReLU with
    ``relu``)."""
    k, m = weight.shape[1], weight.shape[0]
    rows = _rows(x, k)
    y = np.empty((rows.shape[0], m), dtype=np.float32)
    _forward(rows, _rows(weight, k), np.ascontiguousarray(bias.detach().numpy(), dtype=np.float32),
             y, relu)
    return y


def _linear_backward(ctx, g, x, weight):
    """The gradients of ``x``, ``weight`` and ``bias`` for the output gradient rows ``g [r, out]``
    (those ``ctx`` needs; None for the others)."""
    k, m = weight.shape[1], weight.shape[0]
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


class _FixedOrderLinearFunction(torch.autograd.Function):

    @staticmethod
    def forward(ctx, x, weight, bias):
        y = _linear_forward(x, weight, bias)
        ctx.save_for_backward(x, weight)
        return torch.from_numpy(y).reshape(*x.shape[:-1], weight.shape[0])

    @staticmethod
    def backward(ctx, grad):
        x, weight = ctx.saved_tensors
        return _linear_backward(ctx, _rows(grad, weight.shape[0]), x, weight)


class _FixedOrderLinearReluFunction(torch.autograd.Function):
    """``relu(fixed_order_linear(x, weight, bias))`` in one step: the same bits as the two torch
    steps (the ReLU compares and selects, it rounds nothing), without torch's ReLU kernels, which
    the portable capability runs slowly."""

    @staticmethod
    def forward(ctx, x, weight, bias):
        y = _linear_forward(x, weight, bias, relu=True)
        out = torch.from_numpy(y)
        ctx.save_for_backward(x, weight, out)
        return out.reshape(*x.shape[:-1], weight.shape[0])

    @staticmethod
    def backward(ctx, grad):
        x, weight, y = ctx.saved_tensors
        m = weight.shape[0]
        g = _rows(grad, m)
        masked = np.empty_like(g)
        _relu_backward(g, y.numpy(), masked)
        return _linear_backward(ctx, masked, x, weight)


def _check_float32(name: str, x: torch.Tensor, weight: torch.Tensor) -> None:
    if x.dtype != torch.float32 or weight.dtype != torch.float32:
        raise TypeError(f"{name} computes in float32, got {x.dtype} and {weight.dtype}")


def fixed_order_linear(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    """``x[..., in] @ weight[out, in]^T + bias[out]`` (float32) with the fixed summation order of
    the module docstring, differentiable in all three arguments."""
    _check_float32("fixed_order_linear", x, weight)
    return _FixedOrderLinearFunction.apply(x, weight, bias)


def fixed_order_linear_relu(x: torch.Tensor, weight: torch.Tensor,
                            bias: torch.Tensor) -> torch.Tensor:
    """``torch.relu(fixed_order_linear(x, weight, bias))``, bit for bit, forward and backward, in
    one numba step (:class:`_FixedOrderLinearReluFunction`)."""
    _check_float32("fixed_order_linear_relu", x, weight)
    return _FixedOrderLinearReluFunction.apply(x, weight, bias)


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

    def relu(self, x):
        """``torch.relu(self(x))``, bit for bit, in one step (:func:`fixed_order_linear_relu`)."""
        return fixed_order_linear_relu(x, self.weight, self.bias)

    def extra_repr(self) -> str:
        return f"in_features={self.in_features}, out_features={self.out_features}"
