"""The paper's network in torch: :class:`TorchMLPClassifier` (a scikit-learn estimator, see the
convention in :mod:`safeinit.models`), its module :class:`StandardizedNetwork`, deterministic
torch execution, and the ``.pt`` file format (written and read through
:func:`safeinit.models.save_model` / :func:`safeinit.models.read_model_file`).

A module of its own so that importing :mod:`safeinit.models` does not import torch (about a CPU
second per process); :mod:`safeinit.core.portable`, imported first by ``safeinit/__init__.py``, has
pinned torch's CPU kernels before this module imports it.
"""

from __future__ import annotations

import contextlib
import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.utils.multiclass import check_classification_targets, type_of_target
from sklearn.utils.validation import check_is_fitted, validate_data
from torch import nn

from safeinit.core.portable import check_portable_kernels
from safeinit.models.fixed_order import FixedOrderLinear
from safeinit.core.io import sha256_arrays, sha256_bytes
from safeinit.models.base import (MLP_FILE_FORMAT, MLP_FILE_PARAMS, ModelFileError, SavedModel,
                     _check_random_state, model_file_config, validation_split)


# --------------------------------------------------------------------------------------------
# The torch network
# --------------------------------------------------------------------------------------------

@contextlib.contextmanager
def torch_determinism(threads: int):
    """Run torch with ``threads`` intra-op threads and deterministic algorithms, restoring the
    previous settings afterwards (both are process-wide in torch). Raises
    ``safeinit.core.portable.PortableKernelsError`` first if a library runs other CPU kernels than
    the pinned ones."""
    check_portable_kernels(torch)
    previous_threads = torch.get_num_threads()
    previous_deterministic = torch.are_deterministic_algorithms_enabled()
    torch.set_num_threads(int(threads))
    torch.use_deterministic_algorithms(True)
    try:
        yield
    finally:
        torch.set_num_threads(previous_threads)
        torch.use_deterministic_algorithms(previous_deterministic)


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
        return self.output(torch.relu(self.hidden(standardized))).squeeze(-1)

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
        for name in ("hidden_units", "epochs", "batch_size", "torch_threads"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name} must be an int >= 1, got {value!r}")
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
        for layer in (network.hidden, network.output):  # nn.Linear's default initialisation
            torch.nn.init.kaiming_uniform_(layer.weight, a=math.sqrt(5), generator=generator)
            bound = 1.0 / math.sqrt(layer.in_features)
            torch.nn.init.uniform_(layer.bias, -bound, bound, generator=generator)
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


def save_mlp(model: TorchMLPClassifier, history: list[dict], tmp: str) -> None:
    import io

    network = model.torch_module()
    weights = {name: tensor.detach().clone() for name, tensor in network.state_dict().items()
               if name not in ("mean", "std")}
    config = dict(model_file_config(model), n_features=int(model.n_features_in_))
    # saved through a buffer: torch names the archive after the file it writes to (here a random
    # temp name), a buffer gets the fixed name "archive", so equal models give equal bytes
    payload = {"format": MLP_FILE_FORMAT, "config": config, "state_dict": weights,
               "scaler_mean": network.mean.detach().clone(),
               "scaler_std": network.std.detach().clone(),
               "history": [dict(record) for record in history]}
    payload["checksum_sha256"] = mlp_checksum(payload)
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    Path(tmp).write_bytes(buffer.getvalue())


def mlp_checksum(payload: Mapping[str, Any]) -> str:
    """SHA-256 over an MLP file's content: format, config and history (canonical JSON) and every
    tensor (name, dtype, shape, bytes). Any flipped bit of a weight or value changes it."""
    import json

    tensors = {f"state_dict.{name}": tensor for name, tensor in payload["state_dict"].items()}
    tensors.update(scaler_mean=payload["scaler_mean"], scaler_std=payload["scaler_std"])
    if not all(isinstance(t, torch.Tensor) for t in tensors.values()):
        raise TypeError("the model's weights are not all tensors")
    arrays = {name: t.detach().cpu().numpy() for name, t in tensors.items()}
    values = json.dumps({"format": payload["format"], "config": payload["config"],
                         "history": payload["history"]}, sort_keys=True)
    return sha256_bytes(values.encode() + sha256_arrays(arrays).encode())


def _without_pickle_advice(error: Exception) -> str:
    """torch's error text minus its advice to load with ``weights_only=False`` (which would run
    arbitrary code from the file): what the user needs is that the file is not a safe model."""
    first = str(error).strip().splitlines()[0] if str(error).strip() else ""
    if "weights_only" in str(error) or "pickle" in str(error).lower():
        return type(error).__name__
    return f"{type(error).__name__}: {first[:200]}"


def load_mlp(path: Path) -> SavedModel:

    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # noqa: BLE001 - any failure to read is a bad file
        raise ModelFileError(path, "is damaged or not a safeinit model file (it cannot be read "
                                   f"as a safe torch file: {_without_pickle_advice(error)})") \
            from None
    if isinstance(payload, dict) and payload.get("format") == "safeinit-mlp/1":
        raise ModelFileError(path, "was written by an older safeinit (format safeinit-mlp/1, "
                                   "without checksum)")
    if not isinstance(payload, dict) or payload.get("format") != MLP_FILE_FORMAT:
        raise ModelFileError(path, f"is damaged or not a safeinit model file (not a "
                                   f"{MLP_FILE_FORMAT} model file)")
    try:
        checksum = mlp_checksum(payload)
    except (KeyError, TypeError, ValueError, AttributeError) as error:
        raise ModelFileError(path, f"inconsistent content ({type(error).__name__}: {error})") \
            from None
    if payload.get("checksum_sha256") != checksum:
        raise ModelFileError(path, "content does not match its checksum (damaged or edited)")
    try:
        config = dict(payload["config"])
        model = TorchMLPClassifier(**{name: config[name] for name in MLP_FILE_PARAMS})
        model._check_params()
        n_features = int(config["n_features"])
        network = StandardizedNetwork(n_features, int(model.hidden_units))
        _check_mlp_tensors(payload, network)
        network.load_state_dict(dict(payload["state_dict"], mean=payload["scaler_mean"],
                                     std=payload["scaler_std"]))
        history = [dict(record) for record in payload.get("history", [])]
        model.loss_curve_ = [record["train_loss"] for record in history]
        model.validation_loss_curve_ = [record["val_loss"] for record in history
                                        if "val_loss" in record]
    except ModelFileError:
        raise
    except (KeyError, TypeError, ValueError, RuntimeError) as error:
        raise ModelFileError(path, f"inconsistent content ({type(error).__name__}: {error})") \
            from error
    model.network_ = network.eval()
    model.classes_ = np.array([0, 1])
    model.n_features_in_ = n_features
    model.n_iter_ = len(history)
    return SavedModel(model=model, kind="mlp", history=history, config=config)


def _check_mlp_tensors(payload: dict, network) -> None:

    expected = {name: tuple(t.shape) for name, t in network.state_dict().items()}
    tensors = dict(payload["state_dict"], mean=payload["scaler_mean"], std=payload["scaler_std"])
    if set(tensors) != set(expected):
        raise ValueError(f"tensor names {sorted(tensors)} differ from {sorted(expected)}")
    for name, tensor in tensors.items():
        if not isinstance(tensor, torch.Tensor) or tuple(tensor.shape) != expected[name]:
            shape = tuple(tensor.shape) if isinstance(tensor, torch.Tensor) else type(tensor)
            raise ValueError(f"{name} has shape {shape}, expected {expected[name]}")
        if not bool(torch.isfinite(tensor).all()):
            raise ValueError(f"{name} holds NaN or infinite values")
    if not bool((tensors["std"] > 0).all()):
        raise ValueError("scaler_std must be positive")
