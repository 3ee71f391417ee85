"""The paper's network in torch: :class:`TorchMLPClassifier` (a scikit-learn estimator, see the
convention in :mod:`safeinit.models`), its module :class:`StandardizedNetwork`, and its ``.pt``
file (:data:`MLP_FILE`, a format of :mod:`safeinit.models.torch_common`, written and read through
:func:`safeinit.models.save_model` / :func:`safeinit.models.read_model_file`). Deterministic
torch execution (``torch_determinism``) is :mod:`safeinit.models.torch_common`'s.

A module of its own so that importing :mod:`safeinit.models` does not import torch (about a CPU
second per process); :mod:`safeinit.core.portable`, imported first by ``safeinit/__init__.py``, has
pinned torch's CPU kernels before this module imports it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.utils.multiclass import check_classification_targets, type_of_target
from sklearn.utils.validation import check_is_fitted, validate_data
from torch import nn

from safeinit.models.base import (MLP_FILE_FORMAT, MLP_FILE_PARAMS, SavedModel,
                                  _check_random_state, check_int_params, model_file_config,
                                  validation_split)
from safeinit.models.fixed_order import FixedOrderLinear
from safeinit.models.torch_common import (TorchFileFormat, check_tensors, content_checks,
                                          init_linear_layers, torch_determinism)


# --------------------------------------------------------------------------------------------
# The torch network
# --------------------------------------------------------------------------------------------

class StandardizedNetwork(nn.Module):
    """``x[n, d]`` -> ``(x - mean) / std`` -> Linear(d, h) -> ReLU -> Linear(h, 1) -> sigmoid.

    ``forward`` returns the success probability ``[n, 1]``; ``logits`` takes already standardised
    features and returns ``[n]``. ``mean`` and ``std`` are buffers (training-split statistics).
    An older safeinit logged this module to MLflow, so it stays importable as
    ``safeinit.models.StandardizedNetwork``. The layers are :class:`FixedOrderLinear` (sums in
    one order on every CPU), created uninitialised (torch's global random generator is not
    touched); ``TorchMLPClassifier``
    initialises them from its own seeded generator, or ``load_state_dict`` fills them.
    """

    def __init__(self, n_features: int, hidden_units: int):
        super().__init__()
        self.register_buffer("mean", torch.zeros(n_features))
        self.register_buffer("std", torch.ones(n_features))
        self.hidden = FixedOrderLinear(n_features, hidden_units)
        self.output = FixedOrderLinear(hidden_units, 1)

    def standardize(self, x):
        return (x - self.mean) / self.std

    def logits(self, standardized):
        return self.output(self.hidden.relu(standardized)).squeeze(-1)

    def forward(self, x):
        return torch.sigmoid(self.logits(self.standardize(x))).unsqueeze(-1)


class TorchMLPClassifier(ClassifierMixin, BaseEstimator):
    """One hidden ReLU layer, sigmoid output, binary cross-entropy, Adam (METHOD 6).

    Parameters: ``hidden_units`` (width h), ``learning_rate`` (Adam's), ``epochs``,
    ``batch_size`` (rows per mini-batch), ``torch_threads`` (intra-op threads during fit and
    predict), ``validation_fraction`` (share of the rows held out, in [0, 1); 0: none),
    ``random_state`` (non-negative int; see the module docstring for what it seeds).

    ``fit(X, y)`` holds out ``validation_split(len(y), validation_fraction, random_state)`` and
    trains on the rest. The loss is ``BCEWithLogitsLoss`` on the pre-sigmoid output: the same
    binary cross-entropy as sigmoid + ``BCELoss`` but computed stably (no ``log(0)`` for saturated
    outputs). Features are standardised with the training rows' mean and standard deviation (a
    zero deviation becomes 1), stored in the network. Weights are initialised as torch's
    ``nn.Linear`` default and batches shuffled every epoch, both from a ``torch.Generator``
    seeded with ``random_state``; training runs with ``torch_threads`` threads and deterministic
    algorithms, so a retrain with the same data and parameters gives bit-identical weights.

    Fitted attributes: ``network_`` (the ``StandardizedNetwork``), ``classes_``,
    ``n_features_in_``, ``loss_curve_[e]`` (mean of the mini-batch losses during epoch ``e + 1``,
    weighted by batch size), ``validation_loss_curve_[e]`` (loss on the validation rows after the
    epoch; empty without validation rows), ``n_iter_`` (epochs run). Binary only.
    """

    splits_in_fit = True  # fit holds out validation_split(n, validation_fraction, random_state)

    def __init__(self, hidden_units=10, learning_rate=0.01, epochs=60, batch_size=128,
                 torch_threads=1, validation_fraction=0.0, random_state=0):
        self.hidden_units = hidden_units
        self.learning_rate = learning_rate
        self.epochs = epochs
        self.batch_size = batch_size
        self.torch_threads = torch_threads
        self.validation_fraction = validation_fraction
        self.random_state = random_state

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.classifier_tags.multi_class = False
        return tags

    def _check_params(self) -> None:
        check_int_params(self, ("hidden_units", "epochs", "batch_size", "torch_threads"))
        if isinstance(self.learning_rate, bool) or not isinstance(
                self.learning_rate, (int, float, np.integer, np.floating)) \
                or not self.learning_rate > 0:
            raise ValueError(f"learning_rate must be a number > 0, got {self.learning_rate!r}")
        if not isinstance(self.validation_fraction, (int, float, np.integer, np.floating)) \
                or not 0.0 <= self.validation_fraction < 1.0:
            raise ValueError(f"validation_fraction must be in [0, 1), got "
                             f"{self.validation_fraction!r}")
        _check_random_state(self.random_state)

    def fit(self, X, y) -> "TorchMLPClassifier":
        """Train on ``X[n, d]``, ``y[n]`` (two classes), holding out the validation split."""
        self._check_params()
        X, y = validate_data(self, X, y, dtype=np.float64)
        check_classification_targets(y)
        y_type = type_of_target(y, input_name="y")
        if y_type != "binary":
            raise ValueError(f"Only binary classification is supported. The type of the target "
                             f"is {y_type}.")
        self.classes_, y_index = np.unique(y, return_inverse=True)
        if len(self.classes_) != 2:
            raise ValueError(f"{type(self).__name__} is a binary classifier: y needs exactly 2 "
                             f"classes, got {len(self.classes_)} class")
        targets = y_index.astype(float)
        train_idx, val_idx = validation_split(len(targets), float(self.validation_fraction),
                                              self.random_state)
        if len(train_idx) == 0:
            raise ValueError(f"validation_fraction {self.validation_fraction} leaves no training "
                             f"rows of {len(targets)} samples")
        validation = (X[val_idx], targets[val_idx]) if len(val_idx) else None
        with torch_determinism(int(self.torch_threads)):
            generator = torch.Generator().manual_seed(int(self.random_state))
            network = self._initial_network(X[train_idx], generator)
            history = self._train(network, X[train_idx], targets[train_idx], validation,
                                  generator)
        self.network_ = network.eval()
        self.loss_curve_ = [record["train_loss"] for record in history]
        self.validation_loss_curve_ = [record["val_loss"] for record in history
                                       if "val_loss" in record]
        self.n_iter_ = len(history)
        return self

    def predict_proba(self, X) -> np.ndarray:
        """``[n, 2]`` float64: ``(1 - p, p)`` with ``p`` the probability of ``classes_[1]``
        (success)."""
        check_is_fitted(self)
        X = validate_data(self, X, reset=False, dtype=np.float64)
        p = predict_with_network(self.network_, X, int(self.torch_threads))
        return np.stack([1.0 - p, p], axis=1)

    def decision_function(self, X) -> np.ndarray:
        """``[n]`` float64: the network's pre-sigmoid output (logit of ``classes_[1]``)."""
        check_is_fitted(self)
        X = validate_data(self, X, reset=False, dtype=np.float64)
        with torch_determinism(int(self.torch_threads)), torch.no_grad():
            network = self.network_
            out = network.logits(network.standardize(torch.as_tensor(X, dtype=torch.float32)))
        return out.reshape(-1).double().numpy()

    def predict(self, X) -> np.ndarray:
        """``[n]``: ``classes_[1]`` where the decision function is positive, else
        ``classes_[0]``."""
        check_is_fitted(self)
        return self.classes_[(self.decision_function(X) > 0).astype(int)]

    def torch_module(self):
        """The fitted ``StandardizedNetwork`` (raw features in, probability ``[n, 1]`` out)."""
        check_is_fitted(self)
        return self.network_

    def _initial_network(self, X: np.ndarray, generator):

        network = StandardizedNetwork(X.shape[1], int(self.hidden_units))
        std = X.std(axis=0)
        network.mean.copy_(torch.as_tensor(X.mean(axis=0), dtype=torch.float32))
        network.std.copy_(torch.as_tensor(np.where(std > 0, std, 1.0), dtype=torch.float32))
        init_linear_layers((network.hidden, network.output), generator)
        return network

    def _train(self, network, X, y, validation, generator) -> list[dict]:

        def standardized(features):
            with torch.no_grad():
                return network.standardize(torch.as_tensor(features, dtype=torch.float32))

        inputs, targets = standardized(X), torch.as_tensor(y, dtype=torch.float32)
        if validation is not None:
            val_inputs = standardized(validation[0])
            val_targets = torch.as_tensor(validation[1], dtype=torch.float32)
        loss_function = torch.nn.BCEWithLogitsLoss()
        optimizer = torch.optim.Adam(network.parameters(), lr=float(self.learning_rate))
        batch_size = int(self.batch_size)
        history = []
        n_rows = inputs.shape[0]
        for epoch in range(1, int(self.epochs) + 1):
            network.train()
            order = torch.randperm(n_rows, generator=generator)
            loss_sum = 0.0
            for start in range(0, n_rows, batch_size):
                batch = order[start:start + batch_size]
                optimizer.zero_grad()
                loss = loss_function(network.logits(inputs[batch]), targets[batch])
                loss.backward()
                optimizer.step()
                loss_sum += loss.item() * batch.shape[0]
            record = {"epoch": epoch, "train_loss": loss_sum / n_rows}
            if validation is not None:
                network.eval()
                with torch.no_grad():
                    record["val_loss"] = float(loss_function(network.logits(val_inputs),
                                                             val_targets))
            history.append(record)
        return history


def predict_with_network(network, X: np.ndarray, threads: int = 1) -> np.ndarray:
    """Success probabilities ``[n]`` (float64) of a ``StandardizedNetwork`` (or any module that
    maps ``float32[n, d]`` to ``[n, 1]`` probabilities) on ``X[n, d]``."""

    with torch_determinism(threads), torch.no_grad():
        out = network(torch.as_tensor(np.asarray(X, dtype=float), dtype=torch.float32))
    return out.reshape(-1).double().numpy()


def _mlp_tensors(payload: Mapping[str, Any]) -> dict:
    """The tensors of an MLP file by their checksum names: ``state_dict.<name>``, then
    ``scaler_mean`` and ``scaler_std``."""
    tensors = {f"state_dict.{name}": tensor for name, tensor in payload["state_dict"].items()}
    tensors.update(scaler_mean=payload["scaler_mean"], scaler_std=payload["scaler_std"])
    return tensors


#: the ``.pt`` file of a :class:`TorchMLPClassifier`
MLP_FILE = TorchFileFormat(MLP_FILE_FORMAT, "model", _mlp_tensors, older={
    "safeinit-mlp/1": "was written by an older safeinit (format safeinit-mlp/1, without checksum)"})


def save_mlp(model: TorchMLPClassifier, history: list[dict], path) -> Path:
    """Write a fitted :class:`TorchMLPClassifier` and its per-epoch ``history`` to ``path``
    (``.pt``) atomically; equal models give equal bytes."""
    network = model.torch_module()
    weights = {name: tensor.detach().clone() for name, tensor in network.state_dict().items()
               if name not in ("mean", "std")}
    config = dict(model_file_config(model), n_features=int(model.n_features_in_))
    payload = {"format": MLP_FILE_FORMAT, "config": config, "state_dict": weights,
               "scaler_mean": network.mean.detach().clone(),
               "scaler_std": network.std.detach().clone(),
               "history": [dict(record) for record in history]}
    return MLP_FILE.write(payload, path)


def mlp_checksum(payload: Mapping[str, Any]) -> str:
    """SHA-256 over an MLP file's content: format, config and history (canonical JSON) and every
    tensor (name, dtype, shape, bytes). Any flipped bit of a weight or value changes it."""
    return MLP_FILE.checksum(payload)


def load_mlp(path: Path) -> SavedModel:
    """Read a file of :func:`save_mlp`; ``ModelFileError`` naming the file when it is missing,
    unsafe, damaged, edited or inconsistent."""
    payload = MLP_FILE.read(path)
    with content_checks(path):
        config = dict(payload["config"])
        model = TorchMLPClassifier(**{name: config[name] for name in MLP_FILE_PARAMS})
        model._check_params()
        n_features = int(config["n_features"])
        network = StandardizedNetwork(n_features, int(model.hidden_units))
        tensors = dict(payload["state_dict"], mean=payload["scaler_mean"],
                       std=payload["scaler_std"])
        check_tensors(tensors, {name: tuple(t.shape) for name, t in network.state_dict().items()})
        if not bool((tensors["std"] > 0).all()):
            raise ValueError("scaler_std must be positive")
        network.load_state_dict(tensors)
        history = [dict(record) for record in payload.get("history", [])]
        model.loss_curve_ = [record["train_loss"] for record in history]
        model.validation_loss_curve_ = [record["val_loss"] for record in history
                                        if "val_loss" in record]
    model.network_ = network.eval()
    model.classes_ = np.array([0, 1])
    model.n_features_in_ = n_features
    model.n_iter_ = len(history)
    return SavedModel(model=model, kind="mlp", history=history, config=config)
