"""A permutation-invariant network over vehicles that ranks the candidates of a scene.

``docs/method.md`` ("Selectors", "Set network"). Units: metres, seconds, radians.

**Input.** The flat set features ``X[M, N Fv + N^2 Fe]`` of scenes: every vehicle's
:data:`~safeinit.features.set_features.VEHICLE_FEATURES` and every ordered pair's
:data:`~safeinit.features.set_features.PAIR_FEATURES`
(:func:`safeinit.features.set_features.set_feature_matrix`).

**Network** (:class:`SetScorer`, one round of message passing, a Deep Sets model with pairwise
edge features): standardised inputs; an edge MLP ``phi_e([e_ij, v_i, v_j]) -> H``; a vehicle MLP
``phi_v([v_i, mean_j m_ij, max_j m_ij]) -> H``; a readout ``rho([mean_i h_i, max_i h_i]) -> 1``,
the candidate's score (a logit). Means and maxima over vehicles make the score invariant under
every relabelling of the vehicles (up to float summation order).

**Losses** (``loss``), on rows grouped by scene (``groups``; a scene is the ``L`` candidates of
one run, a row of the independent training shards is a group of one):

- ``listwise``: per scene with both outcomes, the cross-entropy between the softmax of its
  candidates' scores and the uniform distribution over its successful candidates
  (:func:`listwise_loss`);
- ``pairwise``: per scene, the mean logistic loss ``log(1 + exp(-(s_a - s_b)))`` over its
  (successful a, failed b) pairs (:func:`pairwise_loss`);
- ``pointwise``: binary cross-entropy of ``sigmoid(s)`` against success, row by row.

The ranking losses are averaged over the batch's scenes that have both outcomes; ``bce_weight``
adds ``bce_weight x`` the pointwise loss of every row (it anchors the scale of the scores and
uses the scenes whose candidates all succeed or all fail).

:class:`SetNetworkRanker` follows the scikit-learn estimator convention (``__init__`` only
stores its arguments). It trains with :func:`safeinit.models.torch_common.torch_determinism`
(fixed threads, deterministic algorithms) and a ``torch.Generator`` seeded with ``random_state``
(from ``SeedSequence``, :func:`safeinit.core.seeding.integer_seed`) for the initial weights and
the batch order, so a retrain is bit-identical. Files (:func:`save_set_network` /
:func:`load_set_network`, :data:`SET_NETWORK_FILE`, a format of
:mod:`safeinit.models.torch_common`): ``torch.save`` of tensors and plain values, read back with
``weights_only=True``, with a SHA-256 over every tensor and value verified on load.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch
from sklearn.base import BaseEstimator, ClassifierMixin
from torch import nn

from safeinit.datasets.scene_shards import within_scene_metrics
from safeinit.features.set_features import (PAIR_FEATURES, VEHICLE_FEATURES, SetFeatureParams,
                                            n_vehicles_of_width, split_feature_matrix)
from safeinit.models.base import ModelFileError, _check_random_state, check_int_params
from safeinit.models.fixed_order import FixedOrderLinear
from safeinit.models.set_pooling import edge_inputs, fused_pooling_supported, pool_partners
from safeinit.models.set_scoring import (compile_set_network, row_scores, scene_scores,
                                         success_probability)  # noqa: F401 (re-exported)
from safeinit.models.set_scoring import probabilities as _probabilities
from safeinit.models.torch_common import (TorchFileFormat, check_tensors, content_checks,
                                          init_linear_layers, torch_determinism)

LOSSES = ("listwise", "pairwise", "pointwise")
SET_NETWORK_FORMAT = "safeinit-setnet/1"
_FV, _FE = len(VEHICLE_FEATURES), len(PAIR_FEATURES)


# --------------------------------------------------------------------------------------------
# the network and the losses
# --------------------------------------------------------------------------------------------
class SetScorer(nn.Module):
    """``(vehicle[B, N, Fv], pair[B, N, N, Fe])`` -> score ``[B]`` (module docstring). The
    standardisation statistics are buffers; the layers (:class:`FixedOrderLinear`) are created
    uninitialised and filled from the estimator's seeded generator or by ``load_state_dict``."""

    def __init__(self, hidden_units: int, edge_units: int | None = None, edge_layers: int = 2):
        super().__init__()
        h = int(hidden_units)
        m = h if edge_units is None else int(edge_units)
        self.edge_layers = int(edge_layers)
        self.register_buffer("vehicle_mean", torch.zeros(_FV))
        self.register_buffer("vehicle_std", torch.ones(_FV))
        self.register_buffer("pair_mean", torch.zeros(_FE))
        self.register_buffer("pair_std", torch.ones(_FE))
        lin = FixedOrderLinear  # sums in one order on every CPU (safeinit.models.fixed_order)
        if self.edge_layers == 2:
            self.edge1, self.edge2 = lin(_FE + 2 * _FV, h), lin(h, m)
        else:  # one layer: the message is relu(W [e_ij, v_i, v_j] + b)
            self.edge1 = lin(_FE + 2 * _FV, m)
        self.node1, self.node2 = lin(_FV + 2 * m, h), lin(h, h)
        self.out1, self.out2 = lin(2 * h, h), lin(h, 1)

    def layers(self):
        """The linear layers in order (edge, node, readout)."""
        edge = (self.edge1, self.edge2) if self.edge_layers == 2 else (self.edge1,)
        return edge + (self.node1, self.node2, self.out1, self.out2)

    def message_width(self) -> int:
        """``H``, the width of the edge messages pooled over partners."""
        return (self.edge2 if self.edge_layers == 2 else self.edge1).out_features

    def forward(self, vehicle, pair, rows=None):
        """Scores ``[B]`` of the scenes ``rows`` (an index tensor; None: all) of ``vehicle
        [M, N, Fv]`` and ``pair [M, N, N, Fe]``."""
        n = vehicle.shape[1]
        if n < 2:
            raise ValueError(f"the set network scores scenes of N >= 2 vehicles, got N = {n}")
        if (fused_pooling_supported(n, self.message_width()) and not vehicle.requires_grad
                and not pair.requires_grad and vehicle.dtype == pair.dtype == torch.float32):
            # the edge inputs and the pooling in numba, the same bits (safeinit.models.set_pooling)
            rows = torch.arange(vehicle.shape[0]) if rows is None else rows
            x, v = edge_inputs(vehicle, pair, rows, self.vehicle_mean, self.vehicle_std,
                               self.pair_mean, self.pair_std)
            node_in = pool_partners(self._messages(x), v, n)
        else:
            if rows is not None:
                vehicle, pair = vehicle[rows], pair[rows]
            node_in = self._pooled_in_torch(vehicle, pair)
        h = self.node2.relu(self.node1.relu(node_in))
        g = torch.cat([h.mean(dim=1), h.amax(dim=1)], dim=-1)
        return self.out2(self.out1.relu(g)).squeeze(-1)

    def _messages(self, edge_in):
        """The edge MLP's messages (``>= 0``) of its inputs ``[..., Fe + 2 Fv]``; the ReLUs run
        inside the linear layers' kernels."""
        e = self.edge1.relu(edge_in)
        return self.edge2.relu(e) if self.edge_layers == 2 else e

    def _pooled_in_torch(self, vehicle, pair):
        """``[B, N, Fv + 2 H]``, ``[v_i, mean_j m_ij, max_j m_ij]``, in torch's operations (the
        reference of :func:`~safeinit.models.set_pooling.pool_partners`)."""
        b, n = vehicle.shape[:2]
        # Only the N (N - 1) pairs i != j go through the edge MLP: a self-pair's message would be
        # zeroed before pooling (and so would its gradient), so leaving it out changes no bit
        # and saves 1/N of the edge work.
        i, j = _off_diagonal(n)
        v = (vehicle - self.vehicle_mean) / self.vehicle_std
        p = (pair[:, i, j] - self.pair_mean) / self.pair_std           # [B, N(N-1), Fe]
        e = self._messages(torch.cat([p, v[:, i], v[:, j]], dim=-1))
        # back into [B, N, N, H] with zero self-pairs: torch's sum over j then adds in the order it
        # always did (over N - 1 terms it adds in another order, and rounds otherwise)
        m = e.shape[-1]
        e = torch.zeros(b, n * n, m, dtype=e.dtype).index_copy(1, i * n + j, e).reshape(b, n, n, m)
        mean_e = e.sum(dim=2) / (n - 1)
        max_e = e.amax(dim=2)         # e >= 0 (ReLU): the zero self-pairs never raise the max
        return torch.cat([v, mean_e, max_e], dim=-1)


def _off_diagonal(n: int):
    """``(i, j)`` index tensors of the ordered pairs ``i != j`` of ``n`` vehicles, ``i`` major."""
    return torch.nonzero(~torch.eye(n, dtype=torch.bool), as_tuple=True)


def listwise_loss(scores, labels, valid):
    """Mean over scenes with both outcomes of ``-sum_{a successful} log softmax(s)_a / #success``.

    ``scores``, ``labels`` (0/1), ``valid`` (bool): ``[G, L]`` padded per scene; a padded entry
    has ``valid`` False. Returns a 0-d tensor (0 when no scene has both outcomes)."""
    pos = labels.bool() & valid
    informative = pos.any(dim=1) & (valid & ~pos).any(dim=1)
    if not bool(informative.any()):
        return scores.sum() * 0.0
    s = scores.masked_fill(~valid, float("-inf"))[informative]
    logp = torch.log_softmax(s, dim=1)
    p = pos[informative]
    per_scene = -(logp.masked_fill(~p, 0.0)).sum(dim=1) / p.sum(dim=1)
    return per_scene.mean()


def pairwise_loss(scores, labels, valid):
    """Mean over scenes with both outcomes of the mean of ``softplus(-(s_a - s_b))`` over its
    (successful a, failed b) pairs. Arguments as :func:`listwise_loss`."""
    pos = labels.bool() & valid
    neg = ~labels.bool() & valid
    pairs = pos[:, :, None] & neg[:, None, :]
    count = pairs.sum(dim=(1, 2))
    informative = count > 0
    if not bool(informative.any()):
        return scores.sum() * 0.0
    s = scores.masked_fill(~valid, 0.0)
    loss = torch.nn.functional.softplus(-(s[:, :, None] - s[:, None, :])).masked_fill(~pairs, 0.0)
    per_scene = loss.sum(dim=(1, 2))[informative] / count[informative]
    return per_scene.mean()


def _padded_groups(groups: np.ndarray) -> np.ndarray:
    """``[G, Lmax]`` row indices per group (in order of first appearance of the sorted ids),
    -1 padded."""
    ids, inverse, counts = np.unique(groups, return_inverse=True, return_counts=True)
    order = np.argsort(inverse, kind="stable")
    out = np.full((len(ids), int(counts.max())), -1, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    for k, (st, c) in enumerate(zip(starts, counts)):
        out[k, :c] = order[st:st + c]
    return out


# --------------------------------------------------------------------------------------------
# the estimator
# --------------------------------------------------------------------------------------------
class SetNetworkRanker(ClassifierMixin, BaseEstimator):
    """The set network trained to rank the candidates of a scene (module docstring).

    ``fit(X, y, groups=None, X_val=None, y_val=None, groups_val=None)`` with ``X`` the flat set
    features (:func:`~safeinit.features.set_features.set_feature_matrix`), ``y`` 0/1 success
    and ``groups`` the scene of each row (None: every row its own scene, so only the pointwise
    term acts). ``decision_function`` is the score (a logit), ``predict_proba`` its sigmoid.
    ``history_``: one record per epoch with the mean training loss and, with a validation set,
    its loss and within-scene metrics."""

    def __init__(self, hidden_units=32, loss="listwise", bce_weight=0.5, learning_rate=3e-3,
                 weight_decay=0.0, epochs=30, batch_groups=64, torch_threads=1, random_state=0,
                 edge_units=None, edge_layers=2):
        self.hidden_units = hidden_units
        self.edge_units = edge_units
        self.edge_layers = edge_layers
        self.loss = loss
        self.bce_weight = bce_weight
        self.learning_rate = learning_rate
        self.weight_decay = weight_decay
        self.epochs = epochs
        self.batch_groups = batch_groups
        self.torch_threads = torch_threads
        self.random_state = random_state

    kind = "set_net"

    def _check_params(self):
        if self.loss not in LOSSES:
            raise ValueError(f"loss must be one of {LOSSES}, got {self.loss!r}")
        check_int_params(self, ("hidden_units", "epochs", "batch_groups", "torch_threads")
                         + (() if self.edge_units is None else ("edge_units",)))
        if self.edge_layers not in (1, 2):
            raise ValueError(f"edge_layers must be 1 or 2, got {self.edge_layers!r}")
        if self.loss == "pointwise" and float(self.bce_weight) <= 0:
            raise ValueError("loss 'pointwise' needs bce_weight > 0")
        _check_random_state(self.random_state)

    def _checked_rows(self, X):
        """``(X, N)``: finite float64 rows of set features, of the fitted N if fitted."""
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or not np.all(np.isfinite(X)):
            raise ValueError("X must be a finite [n, d] array of set features")
        n = n_vehicles_of_width(X.shape[1])
        if getattr(self, "n_vehicles_", None) is not None and n != self.n_vehicles_:
            raise ValueError(f"X holds the features of N = {n}, the model was fitted on "
                             f"N = {self.n_vehicles_}")
        return X, n

    def _tensors(self, X):
        X, n = self._checked_rows(X)
        vehicle, pair = split_feature_matrix(X, n)
        return (torch.as_tensor(vehicle, dtype=torch.float32),
                torch.as_tensor(pair, dtype=torch.float32), n)

    def fit(self, X, y, groups=None, X_val=None, y_val=None, groups_val=None):
        """Fit on the rows of one N (class docstring)."""
        self._check_params()
        self.n_vehicles_ = None  # a refit may change N
        block = self._block(X, y, groups)
        self.n_vehicles_ = block[-1]
        self.n_features_in_ = int(np.asarray(X).shape[1])
        validation = None if X_val is None else [(X_val, y_val, groups_val)]
        return self._train([block], validation)

    def fit_blocks(self, blocks, validation_blocks=None):
        """Fit one network on the rows of several N: ``blocks`` is ``[(X_N, y_N, groups_N),
        ...]``, one per team size (the flat set features of that N). The standardisation
        statistics pool every N's vehicles and pairs; each batch holds the scenes of one N (its
        tensors are ``[B, N, ...]``) and every epoch visits all batches of every N in one seeded
        random order, so an N's share of the updates is its share of the scenes. The fitted
        model scores scenes of any N (``n_vehicles_`` is None; ``train_n_`` lists the N it saw).
        ``validation_blocks``: the same form (``within-scene`` metrics per block, averaged)."""
        self._check_params()
        if not blocks:
            raise ValueError("fit_blocks needs at least one (X, y, groups) block")
        self.n_vehicles_ = None
        prepared = [self._block(X, y, g) for X, y, g in blocks]
        ns = [b[-1] for b in prepared]
        if len(set(ns)) != len(ns):
            raise ValueError(f"fit_blocks: one block per N, got N = {ns}")
        self.n_vehicles_ = None
        self.train_n_ = sorted(ns)
        self.n_features_in_ = None
        return self._train(prepared, validation_blocks)

    def _block(self, X, y, groups):
        """``(vehicle, pair, targets, padded groups, N)`` tensors of one N's rows."""
        y = np.asarray(y)
        if y.ndim != 1 or y.shape[0] != np.asarray(X).shape[0] or not np.all((y == 0) | (y == 1)):
            raise ValueError("y must be [n] of 0/1 matching X")
        groups = np.arange(len(y)) if groups is None else np.asarray(groups)
        if groups.shape != y.shape:
            raise ValueError("groups must be [n] matching y")
        vehicle, pair, n = self._tensors(X)
        return (vehicle, pair, torch.as_tensor(y, dtype=torch.float32),
                torch.as_tensor(_padded_groups(groups)), n)

    def _train(self, blocks, validation):
        self.classes_ = np.array([0, 1])
        batch = int(self.batch_groups)
        with torch_determinism(int(self.torch_threads)):
            generator = torch.Generator().manual_seed(int(self.random_state))
            net = self._initial_network(blocks, generator)
            optimizer = torch.optim.Adam(net.parameters(), lr=float(self.learning_rate),
                                         weight_decay=float(self.weight_decay))
            history = []
            for epoch in range(1, int(self.epochs) + 1):
                net.train()
                batches = []
                for b, (_, _, _, padded, _) in enumerate(blocks):
                    order = torch.randperm(padded.shape[0], generator=generator)
                    batches += [(b, order[start:start + batch])
                                for start in range(0, len(order), batch)]
                if len(blocks) > 1:  # one N per batch, the batches of every N interleaved
                    batches = [batches[i] for i in torch.randperm(len(batches),
                                                                   generator=generator).tolist()]
                total = 0.0
                for b, rows in batches:
                    vehicle, pair, targets, padded, _ = blocks[b]
                    optimizer.zero_grad()
                    loss = self._batch_loss(net, vehicle, pair, targets, padded[rows])
                    loss.backward()
                    optimizer.step()
                    total += loss.item()
                record = {"epoch": epoch, "train_loss": total / len(batches)}
                self.network_ = net.eval()
                if validation:
                    parts = [self._validation(*v) for v in validation]
                    record.update({k: float(np.mean([p[k] for p in parts])) for k in parts[0]})
                history.append(record)
        self.network_ = net.eval()
        self.history_ = history
        return self

    def _initial_network(self, blocks, generator):
        net = self._network()
        with torch.no_grad():
            vehicles, pairs = [], []
            for vehicle, pair, *_ in blocks:
                n = vehicle.shape[1]
                off = ~torch.eye(n, dtype=torch.bool)
                vehicles.append(vehicle.reshape(-1, _FV))
                pairs.append(pair[:, off].reshape(-1, _FE))    # [M N(N-1), Fe]
            for name, parts in (("vehicle", vehicles), ("pair", pairs)):
                # numpy sums row after row (no thread splits the rows, unlike torch's reduction)
                rows = np.concatenate([p.numpy() for p in parts]).astype(np.float64)
                mean, std = rows.mean(axis=0), rows.std(axis=0)
                getattr(net, f"{name}_mean").copy_(torch.from_numpy(mean).float())
                getattr(net, f"{name}_std").copy_(torch.from_numpy(np.where(std > 0, std, 1.0)).float())
        init_linear_layers(net.layers(), generator)
        return net

    def _batch_loss(self, net, vehicle, pair, targets, idx):
        valid = idx >= 0
        rows = idx[valid]
        scores = net(vehicle, pair, rows)
        padded = torch.zeros(idx.shape, dtype=scores.dtype).masked_scatter(valid, scores)
        labels = torch.zeros(idx.shape, dtype=scores.dtype).masked_scatter(valid, targets[rows])
        loss = scores.sum() * 0.0
        if self.loss == "listwise":
            loss = loss + listwise_loss(padded, labels, valid)
        elif self.loss == "pairwise":
            loss = loss + pairwise_loss(padded, labels, valid)
        if float(self.bce_weight) > 0:
            loss = loss + float(self.bce_weight) * torch.nn.functional \
                .binary_cross_entropy_with_logits(scores, targets[rows])
        return loss

    def _validation(self, X_val, y_val, groups_val) -> dict:
        scores = self.decision_function(X_val)
        y_val = np.asarray(y_val)
        out = {}
        if groups_val is not None:
            padded = _padded_groups(np.asarray(groups_val))
            if (padded >= 0).all():        # equal-size scenes: the within-scene metrics
                m = within_scene_metrics(scores[padded], y_val[padded].astype(bool))
                out.update(val_within_scene_auc=m["within_scene_auc"],
                           val_top1_success=m["top1_success"])
        p = 1.0 / (1.0 + np.exp(-scores))
        p = np.clip(p, 1e-15, 1 - 1e-15)
        out["val_loss"] = float(-np.mean(y_val * np.log(p) + (1 - y_val) * np.log1p(-p)))
        return out

    def _check_fitted(self):
        if getattr(self, "network_", None) is None:
            raise RuntimeError("SetNetworkRanker is not fitted: call fit first")

    def decision_function(self, X) -> np.ndarray:
        """Scores ``[n]`` (float64 of the float32 logits) of flat set-feature rows ``X``, by the
        numba forward pass :func:`safeinit.models.set_scoring.row_scores` (torch only trains)."""
        self._check_fitted()
        X, n = self._checked_rows(X)
        return row_scores(compile_set_network(self), X, n)

    def scene_decision_function(self, states, goals, grid, params: SetFeatureParams,
                                threads: int = 1) -> np.ndarray:
        """Scores ``[M]`` of scenes ``states[M, N, 3]``, ``goals[M, N, 2]``, features and network
        in one numba pass on ``threads`` threads (:func:`safeinit.models.set_scoring.scene_scores`):
        the same bits as ``decision_function(set_feature_matrix(states, goals, grid, params))``."""
        self._check_fitted()
        n = np.shape(states)[-2] if np.ndim(states) == 3 else None
        if n is None or (self.n_vehicles_ is not None and n != self.n_vehicles_):
            raise ValueError(f"scenes of N = {n} vehicles ([M, N, 3] expected), the model was "
                             f"fitted on N = {self.n_vehicles_}")
        return scene_scores(compile_set_network(self), states, goals, grid, params, threads)

    def torch_decision_function(self, X) -> np.ndarray:
        """The scores of torch's forward pass (the training graph; within ~1e-5 of
        :meth:`decision_function`)."""
        self._check_fitted()
        vehicle, pair, _ = self._tensors(X)
        with torch_determinism(int(self.torch_threads)), torch.no_grad():
            return self.network_(vehicle, pair).double().numpy()

    def predict_proba(self, X) -> np.ndarray:
        """``[n, 2]``: ``(1 - p, p)`` with ``p = sigmoid(score)``."""
        return _probabilities(self.decision_function(X))

    def predict(self, X) -> np.ndarray:
        return (self.decision_function(X) > 0).astype(np.int64)

    def params(self) -> dict:
        """Hyper-parameters as plain values (what the file and MLflow record)."""
        return {"kind": self.kind, "hidden_units": int(self.hidden_units), "loss": str(self.loss),
                "bce_weight": float(self.bce_weight), "learning_rate": float(self.learning_rate),
                "weight_decay": float(self.weight_decay), "epochs": int(self.epochs),
                "batch_groups": int(self.batch_groups), "torch_threads": int(self.torch_threads),
                "random_state": int(self.random_state),
                "edge_units": None if self.edge_units is None else int(self.edge_units),
                "edge_layers": int(self.edge_layers)}

    def _network(self) -> SetScorer:
        return SetScorer(int(self.hidden_units), self.edge_units, int(self.edge_layers))


# --------------------------------------------------------------------------------------------
# files
# --------------------------------------------------------------------------------------------
def _set_network_tensors(payload: Mapping[str, Any]) -> dict:
    """The tensors of a set-network file by their checksum names: the state dict's."""
    return dict(payload["state_dict"])


#: the ``.pt`` file of a :class:`SetNetworkRanker`
SET_NETWORK_FILE = TorchFileFormat(SET_NETWORK_FORMAT, "set-network", _set_network_tensors)


def is_set_network_file(path) -> bool:
    """Whether ``path`` (a ``.pt`` file) holds a set network (format ``safeinit-setnet/1``), read
    with ``weights_only=True``; False for any other or unreadable file."""
    return SET_NETWORK_FILE.holds(path)


def _team_sizes(model: SetNetworkRanker) -> dict:
    """The file's record of the N a model reads: ``n_vehicles`` (None for any N, then
    ``train_n``, the N it was trained on)."""
    if model.n_vehicles_ is None:
        return {"n_vehicles": None, "train_n": [int(k) for k in model.train_n_]}
    return {"n_vehicles": int(model.n_vehicles_)}


def save_set_network(model: SetNetworkRanker, path) -> Path:
    """Write a fitted :class:`SetNetworkRanker` to ``path`` (``.pt``) atomically; equal models
    give equal bytes (saved through a buffer, so the archive name is fixed)."""
    path = Path(path)
    model._check_fitted()
    if path.suffix != ".pt":
        raise ModelFileError(path, "a set network is saved to a '.pt' file")
    payload = {"format": SET_NETWORK_FORMAT,
               "config": dict(model.params(), **_team_sizes(model)),
               "state_dict": {k: v.detach().clone() for k, v in model.network_.state_dict().items()},
               "history": [dict(r) for r in model.history_]}
    return SET_NETWORK_FILE.write(payload, path)


def load_set_network(path) -> SetNetworkRanker:
    """Read a file of :func:`save_set_network`; ``ModelFileError`` naming the file when it is
    missing, unsafe, damaged, edited or inconsistent."""
    payload = SET_NETWORK_FILE.read(path)
    with content_checks(path):
        config = dict(payload["config"])
        n = config.pop("n_vehicles")
        train_n = config.pop("train_n", None)
        config.pop("kind")
        model = SetNetworkRanker(**config)
        net = model._network()
        check_tensors(payload["state_dict"],
                      {name: tuple(t.shape) for name, t in net.state_dict().items()})
        net.load_state_dict(payload["state_dict"])
    model.network_ = net.eval()
    model.classes_ = np.array([0, 1])
    if n is None:  # one network for any N (fit_blocks)
        model.n_vehicles_, model.n_features_in_ = None, None
        model.train_n_ = [int(k) for k in train_n]
    else:
        model.n_vehicles_ = int(n)
        model.n_features_in_ = model.n_vehicles_ * _FV + model.n_vehicles_ ** 2 * _FE
    model.history_ = [dict(r) for r in payload.get("history", [])]
    return model
