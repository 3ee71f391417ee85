"""The fixed-order kernels (safeinit.models.fixed_order) against sums written out in their
documented order, and the fused linear + ReLU and the set network's pair pooling against the
torch steps they replace, bit for bit."""

import subprocess
import sys

import numpy as np
import pytest
import torch

from safeinit.models.fixed_order import (FixedOrderLinear, _backward_input, _backward_weights,
                                         _forward, fixed_order_linear, fixed_order_linear_relu)
from safeinit.models.set_network import _FV, SetScorer
from safeinit.models.torch_common import init_linear_layers, torch_determinism


def _in_order(start, terms):
    """``start + terms[0] + terms[1] + ...`` in float32, one addition after the other; ``start``
    ``[n, m]``, ``terms`` ``[K, n, m]`` (each term already rounded to float32)."""
    total = np.array(start, dtype=np.float32)
    for term in terms:
        total = (total + term).astype(np.float32)
    return total


def _arrays(rng, n, k, m, zeros=0.3):
    x = rng.normal(size=(n, k)).astype(np.float32)
    x[rng.random((n, k)) < zeros] = 0.0            # as after a ReLU
    w = rng.normal(size=(m, k)).astype(np.float32)
    b = rng.normal(size=m).astype(np.float32)
    g = rng.normal(size=(n, m)).astype(np.float32)
    g[rng.random((n, m)) < zeros] = 0.0
    return x, w, b, g


# n: below one tile, more than one tile with a ragged last one, not a multiple of four rows
@pytest.mark.parametrize("n,k,m", [(1, 1, 1), (7, 5, 3), (261, 9, 4), (530, 13, 17)])
def test_kernels_sum_in_their_documented_order(n, k, m):
    x, w, b, g = _arrays(np.random.default_rng(n), n, k, m)
    y = np.empty((n, m), np.float32)
    _forward(x, w, b, y)
    want = _in_order(np.broadcast_to(b, (n, m)), [x[:, [f]] * w[:, f] for f in range(k)])
    assert y.tobytes() == want.tobytes()                  # bias first, then inputs in order

    gx = np.empty((n, k), np.float32)
    _backward_input(g, w, gx)
    want = _in_order(np.zeros((n, k)), [g[:, [o]] * w[o] for o in range(m)])
    assert gx.tobytes() == want.tobytes()                 # outputs in order

    gw, gb = np.empty((m, k), np.float32), np.empty(m, np.float32)
    _backward_weights(g, x, gw, gb)
    want = _in_order(np.zeros((m, k)), [np.outer(g[r], x[r]).astype(np.float32) for r in range(n)])
    assert gw.tobytes() == want.tobytes()                 # rows in order
    assert gb.tobytes() == _in_order(np.zeros(m), list(g)).tobytes()


def test_linear_relu_is_the_relu_of_the_linear_layer_bit_for_bit():
    rng = np.random.default_rng(3)
    layer = FixedOrderLinear(6, 5)
    with torch.no_grad():
        layer.weight.copy_(torch.as_tensor(rng.normal(size=(5, 6))))
        layer.bias.copy_(torch.as_tensor(rng.normal(size=5)))
    x = torch.as_tensor(rng.normal(size=(4, 7, 6)), dtype=torch.float32).requires_grad_(True)
    g = torch.as_tensor(rng.normal(size=(4, 7, 5)), dtype=torch.float32)
    fused = layer.relu(x)
    steps = torch.relu(layer(x))
    assert fused.shape == (4, 7, 5) and bool((fused == 0).any()) and bool((fused > 0).any())
    assert fused.detach().numpy().tobytes() == steps.detach().numpy().tobytes()
    for a, c in zip(torch.autograd.grad(fused, (x, layer.weight, layer.bias), g),
                    torch.autograd.grad(steps, (x, layer.weight, layer.bias), g)):
        assert a.numpy().tobytes() == c.numpy().tobytes()
    with pytest.raises(TypeError, match="float32"):
        fixed_order_linear_relu(x.double(), layer.weight, layer.bias)
    with pytest.raises(TypeError, match="float32"):
        fixed_order_linear(x.double(), layer.weight, layer.bias)


def _all_pairs_forward(net, vehicle, pair):
    """The set network as first written: every ordered pair, self-pairs included, through the
    edge MLP, then the self-pairs zeroed before pooling."""
    b, n = vehicle.shape[:2]
    v = (vehicle - net.vehicle_mean) / net.vehicle_std
    p = (pair - net.pair_mean) / net.pair_std
    vi = v[:, :, None, :].expand(b, n, n, _FV)
    vj = v[:, None, :, :].expand(b, n, n, _FV)
    e = torch.relu(net.edge1(torch.cat([p, vi, vj], dim=-1)))
    if net.edge_layers == 2:
        e = torch.relu(net.edge2(e))
    e = e * (1.0 - torch.eye(n, dtype=e.dtype))[None, :, :, None]
    h = torch.cat([v, e.sum(dim=2) / (n - 1), e.amax(dim=2)], dim=-1)
    h = torch.relu(net.node2(torch.relu(net.node1(h))))
    g = torch.cat([h.mean(dim=1), h.amax(dim=1)], dim=-1)
    return net.out2(torch.relu(net.out1(g))).squeeze(-1)


@pytest.mark.parametrize("n,edge_layers", [(2, 2), (4, 1), (6, 2), (9, 2)])
def test_set_network_skips_the_self_pairs_without_changing_a_bit(n, edge_layers):
    """Scores and every weight's gradient equal those of the all-pairs network, bit for bit."""
    rng = np.random.default_rng(n)
    with torch_determinism(1):
        net = SetScorer(12, 8, edge_layers)
        init_linear_layers(net.layers(), torch.Generator().manual_seed(n))
        vehicle = torch.as_tensor(rng.normal(size=(11, n, 6)), dtype=torch.float32)
        pair = torch.as_tensor(rng.normal(size=(11, n, n, 13)), dtype=torch.float32)
        weights = torch.linspace(-1.0, 1.0, 11)
        results = []
        for forward in (_all_pairs_forward, SetScorer.forward):
            scores = forward(net, vehicle, pair)
            grads = torch.autograd.grad((scores * weights).sum(), list(net.parameters()))
            results.append([t.numpy().tobytes() for t in (scores.detach(), *grads)])
    assert results[0] == results[1]


def test_set_network_needs_two_vehicles():
    net = SetScorer(4, 4)
    init_linear_layers(net.layers(), torch.Generator().manual_seed(0))
    with pytest.raises(ValueError, match="N >= 2"):
        net(torch.zeros(3, 1, 6), torch.zeros(3, 1, 1, 13))


def test_determinism_is_set_and_restored_without_loading_torchs_compiler():
    """torch.use_deterministic_algorithms imports torch._inductor (1.6 s a process); safeinit
    sets the same eager flag without it."""
    script = ("import sys, safeinit, torch\n"
              "from safeinit.models.torch_common import torch_determinism\n"
              "before = torch.are_deterministic_algorithms_enabled()\n"
              "with torch_determinism(1):\n"
              "    inside = torch.are_deterministic_algorithms_enabled()\n"
              "print(before, inside, torch.are_deterministic_algorithms_enabled(),\n"
              "      'torch._inductor.config' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=120, check=True).stdout.split()
    assert out == ["False", "True", "False", "False"]
