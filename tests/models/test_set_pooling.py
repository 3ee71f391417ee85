"""The set network's fused edge inputs and pooling (safeinit.models.set_pooling) against the
torch operations they replace, bit for bit, forward and backward."""

import numpy as np
import pytest
import torch

from safeinit.models.set_network import _FE, _FV, SetScorer
from safeinit.models.set_pooling import (MAX_POOLED_N, ROW_SUM_WIDTHS, edge_inputs,
                                         fused_pooling_supported, pool_partners)
from safeinit.models.torch_common import init_linear_layers, torch_determinism


def _off_diagonal(n):
    return torch.nonzero(~torch.eye(n, dtype=torch.bool), as_tuple=True)


def _messages(rng, b, n, h):
    """ReLU-like messages ``[B, N (N - 1), H]``: zeros (ties at the maximum), equal values and
    magnitudes over eight decades, so that another summation order would round otherwise."""
    e = rng.random((b, n * (n - 1), h)) * 10.0 ** rng.integers(-4, 4, (b, n * (n - 1), h))
    e[rng.random(e.shape) < 0.3] = 0.0
    e[:, 0] = e[:, -1]                              # ties between partners
    return torch.as_tensor(e, dtype=torch.float32)


def _pooled_by_torch(e, v, n):
    b, _, h = e.shape
    i, j = _off_diagonal(n)
    full = torch.zeros(b, n * n, h).index_copy(1, i * n + j, e).reshape(b, n, n, h)
    return torch.cat([v, full.sum(dim=2) / (n - 1), full.amax(dim=2)], dim=-1)


@pytest.mark.parametrize("h", [2, 3, 8, 16, 24, 31])
def test_pooling_is_torchs_bit_for_bit_forward_and_backward(h):
    rng = np.random.default_rng(h)
    with torch_determinism(1):
        for n in range(2, MAX_POOLED_N + 1):
            e = _messages(rng, 9, n, h)
            v = torch.as_tensor(rng.normal(size=(9, n, _FV)), dtype=torch.float32)
            g = torch.as_tensor(rng.normal(size=(9, n, _FV + 2 * h)), dtype=torch.float32)
            results = []
            for pool in (pool_partners, _pooled_by_torch):
                x = e.clone().requires_grad_(True)
                out = pool(x, v, n)
                (grad,) = torch.autograd.grad(out, x, g)
                results.append((out.detach().numpy().tobytes(), grad.numpy().tobytes()))
            assert results[0] == results[1], f"N = {n}, H = {h}"


def test_the_widths_outside_the_list_are_summed_in_another_order():
    """Why the list: at H = 32 torch sums the partners in order, not interleaved, so the fused
    pooling would round otherwise there (the network then keeps torch's operations)."""
    rng = np.random.default_rng(0)
    n, h = 6, 32
    assert h not in ROW_SUM_WIDTHS and not fused_pooling_supported(n, h)
    assert not fused_pooling_supported(MAX_POOLED_N + 1, 16) and fused_pooling_supported(n, 16)
    e = _messages(rng, 9, n, h)
    v = torch.zeros(9, n, _FV)
    with torch_determinism(1):
        assert (pool_partners(e, v, n).numpy().tobytes()
                != _pooled_by_torch(e, v, n).numpy().tobytes())


def test_edge_inputs_are_torchs_gather_and_standardisation():
    rng = np.random.default_rng(1)
    n = 5
    vehicle = torch.as_tensor(rng.normal(size=(12, n, _FV)) * 30, dtype=torch.float32)
    pair = torch.as_tensor(rng.normal(size=(12, n, n, _FE)) * 30, dtype=torch.float32)
    vm, vs = (torch.as_tensor(rng.normal(size=_FV), dtype=torch.float32),
              torch.as_tensor(rng.random(_FV) * 9 + 0.1, dtype=torch.float32))
    pm, ps = (torch.as_tensor(rng.normal(size=_FE), dtype=torch.float32),
              torch.as_tensor(rng.random(_FE) * 9 + 0.1, dtype=torch.float32))
    rows = torch.as_tensor([7, 0, 7, 11, 3])
    x, v = edge_inputs(vehicle, pair, rows, vm, vs, pm, ps)
    i, j = _off_diagonal(n)
    want_v = (vehicle[rows] - vm) / vs
    want_x = torch.cat([(pair[rows][:, i, j] - pm) / ps, want_v[:, i], want_v[:, j]], dim=-1)
    assert v.numpy().tobytes() == want_v.numpy().tobytes()
    assert x.numpy().tobytes() == want_x.numpy().tobytes()
    for bad in ([12], [-1]):                        # numba would read past the block
        with pytest.raises(IndexError, match="rows must lie in"):
            edge_inputs(vehicle, pair, torch.as_tensor(bad), vm, vs, pm, ps)


@pytest.mark.parametrize("edge_units", [16, 32])      # fused, and torch's operations
def test_the_network_scores_a_batch_of_rows_as_the_rows_themselves(edge_units):
    rng = np.random.default_rng(2)
    with torch_determinism(1):
        net = SetScorer(12, edge_units)
        init_linear_layers(net.layers(), torch.Generator().manual_seed(4))
        vehicle = torch.as_tensor(rng.normal(size=(10, 4, _FV)), dtype=torch.float32)
        pair = torch.as_tensor(rng.normal(size=(10, 4, 4, _FE)), dtype=torch.float32)
        rows = torch.as_tensor([3, 9, 3, 0])
        results = []
        for scores in (net(vehicle, pair, rows), net(vehicle[rows], pair[rows])):
            grads = torch.autograd.grad(scores.sum(), list(net.parameters()))
            results.append([t.numpy().tobytes() for t in (scores.detach(), *grads)])
    assert results[0] == results[1]


def test_pooling_refuses_other_dtypes():
    with pytest.raises(TypeError, match="float32"):
        pool_partners(torch.zeros(1, 2, 3, dtype=torch.float64), torch.zeros(1, 2, _FV), 2)
