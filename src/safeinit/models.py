"""Classifiers of run success behind one interface, their metrics, and safe save/load.

Every model has ``fit(X, y, X_val=None, y_val=None) -> self`` and ``predict_proba(X) -> [n, 2]``
(column 1 is the probability of success, ``y = 1``), scikit-learn style, with an explicit integer
``random_state``. ``X`` is ``[n, d]`` (``d = 5N`` or ``6N``, see features.py), ``y`` is ``[n]`` of
0/1. After ``fit``, ``history_`` is a list of dicts, one per epoch:
``{"epoch": 1-based int, "train_loss": float, "val_loss": float (only with a validation set)}``
(binary cross-entropy in nats).

- ``MLPClassifier``: the paper's network (METHOD 6) in torch.
- ``LogisticBaseline``, ``GradientBoostingBaseline``: scikit-learn baselines.

Files (``save_model`` / ``load_model``), chosen by suffix, both written atomically (temp file in
the same folder, then ``os.replace``):

- ``.pt`` (MLP): ``torch.save`` of a dict of tensors and plain Python values
  (``state_dict``, ``scaler_mean``, ``scaler_std``, ``config``, ``history``, ``format``), read back
  with ``torch.load(weights_only=True)``: no arbitrary pickle is ever executed. The dict also
  holds ``checksum_sha256`` over every tensor and value (:func:`mlp_checksum`), verified on load.
- ``.skops`` (baselines): ``skops.io`` (a zip of JSON and numpy arrays, no pickle), loaded with an
  explicit allow-list of types (``SKOPS_TRUSTED_TYPES``); a file that needs any other type is
  refused. skops is what MLflow itself uses for scikit-learn models. The zip comment holds a
  SHA-256 of every member (``safeinit-sha256:<hex>``), verified before skops reads the file.

Both files are byte-reproducible: saving an equal model again gives the same bytes (see
``deterministic_skops``), so a file checksum tells a changed model from a re-saved one.

A missing, corrupted, edited or inconsistent file raises ``ModelFileError`` naming the file and
the remedy (delete it, or ``python -m safeinit.verify OUTPUT_DIR --delete``, then rerun).
"""

from __future__ import annotations

import contextlib
import hashlib
import math
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
import torch
from torch import nn

from ._torch_env import check_torch_kernels
from .io import DataFileError, atomic_path, sha256_arrays, sha256_bytes

MODEL_KINDS = ("mlp", "logistic", "gbm")
MODEL_FILE_SUFFIXES = {"mlp": ".pt", "logistic": ".skops", "gbm": ".skops", "hgb": ".skops"}
MLP_FILE_FORMAT = "safeinit-mlp/2"        # /2: with checksum_sha256 (/1 had none)
SKLEARN_FILE_FORMAT = "safeinit-sklearn/2"  # /2: with the checksum in the zip comment
SKOPS_CHECKSUM_PREFIX = b"safeinit-sha256:"
# Types outside skops' default trusted set that our baselines contain (the tree of a boosting
# stage). Anything else in a .skops file is refused.
SKOPS_TRUSTED_TYPES = ("sklearn.tree._tree.Tree",
                       # a tree of HistGradientBoostingClassifier (the selector interaction_gbm)
                       "sklearn.ensemble._hist_gradient_boosting.predictor.TreePredictor")
_PROBABILITY_CLIP = 1e-15


class ModelFileError(DataFileError):
    """A model file is missing, corrupted or inconsistent; the message names the file."""

    def __init__(self, path, reason: str):
        self.path = Path(path)
        super().__init__(f"model file {self.path}: {reason}")


# --------------------------------------------------------------------------------------------
# Data helpers and metrics
# --------------------------------------------------------------------------------------------

def train_val_split(n: int, fraction: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Random split of ``n`` row indices: ``(train_idx, val_idx)``, each sorted, with
    ``round(fraction * n)`` validation rows. Deterministic given the generator's state."""
    if not 0.0 <= fraction < 1.0:
        raise ValueError(f"validation fraction must be in [0, 1), got {fraction}")
    permutation = rng.permutation(n)
    n_val = int(round(fraction * n))
    return np.sort(permutation[n_val:]), np.sort(permutation[:n_val])


def classification_metrics(y_true, p) -> dict[str, float]:
    """``{"auc", "accuracy", "brier", "log_loss"}`` of success probabilities ``p`` (``[n]`` or a
    ``predict_proba`` output ``[n, 2]``) against 0/1 labels ``y_true[n]``. Accuracy thresholds at
    0.5; the log loss (nats) clips probabilities to ``[1e-15, 1 - 1e-15]``; AUC is NaN when
    ``y_true`` holds a single class."""
    from sklearn.metrics import roc_auc_score

    y = _check_labels(y_true)
    p = np.asarray(p, dtype=float)
    if p.ndim == 2 and p.shape[1] == 2:
        p = p[:, 1]
    if p.shape != y.shape:
        raise ValueError(f"probabilities {p.shape} do not match labels {y.shape}")
    clipped = np.clip(p, _PROBABILITY_CLIP, 1.0 - _PROBABILITY_CLIP)
    auc = float(roc_auc_score(y, p)) if np.unique(y).size == 2 else math.nan
    return {
        "auc": auc,
        "accuracy": float(np.mean((p >= 0.5) == (y == 1))),
        "brier": float(np.mean((p - y) ** 2)),
        "log_loss": float(-np.mean(y * np.log(clipped) + (1 - y) * np.log1p(-clipped))),
    }


def _check_features(X, n_features: int | None = None) -> np.ndarray:
    X = np.asarray(X, dtype=float)
    if X.ndim != 2:
        raise ValueError(f"X must be [n, d], got shape {X.shape}")
    if n_features is not None and X.shape[1] != n_features:
        raise ValueError(f"X has {X.shape[1]} features, the model was fitted on {n_features}")
    if not np.all(np.isfinite(X)):
        raise ValueError("X contains NaN or infinite values")
    return X


def _check_labels(y, n_rows: int | None = None) -> np.ndarray:
    y = np.asarray(y)
    if y.ndim != 1 or (n_rows is not None and y.shape[0] != n_rows):
        raise ValueError(f"y must be [n] matching X, got shape {y.shape}")
    if not np.all((y == 0) | (y == 1)):
        raise ValueError("y must hold only 0 and 1")
    return y.astype(float)


def _binary_cross_entropy(y: np.ndarray, p1: np.ndarray) -> float:
    clipped = np.clip(p1, _PROBABILITY_CLIP, 1.0 - _PROBABILITY_CLIP)
    return float(-np.mean(y * np.log(clipped) + (1 - y) * np.log1p(-clipped)))


def _check_random_state(random_state) -> int:
    if isinstance(random_state, bool) or not isinstance(random_state, (int, np.integer)) \
            or random_state < 0:
        raise ValueError(f"random_state must be a non-negative int, got {random_state!r}")
    return int(random_state)


# --------------------------------------------------------------------------------------------
# The torch network
# --------------------------------------------------------------------------------------------

@contextlib.contextmanager
def torch_determinism(threads: int):
    """Run torch with ``threads`` intra-op threads and deterministic algorithms, restoring the
    previous settings afterwards (both are process-wide in torch)."""
    check_torch_kernels(torch)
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
    This is the module that MLflow logs, so it must stay importable as
    ``safeinit.models.StandardizedNetwork``. The layers are created uninitialised
    (``skip_init``: torch's global random generator is not touched); ``MLPClassifier``
    initialises them from its own seeded generator, or ``load_state_dict`` fills them.
    """

    def __init__(self, n_features: int, hidden_units: int):
        super().__init__()
        self.register_buffer("mean", torch.zeros(n_features))
        self.register_buffer("std", torch.ones(n_features))
        self.hidden = nn.utils.skip_init(nn.Linear, n_features, hidden_units)
        self.output = nn.utils.skip_init(nn.Linear, hidden_units, 1)

    def standardize(self, x):
        return (x - self.mean) / self.std

    def logits(self, standardized):
        return self.output(torch.relu(self.hidden(standardized))).squeeze(-1)

    def forward(self, x):
        return torch.sigmoid(self.logits(self.standardize(x))).unsqueeze(-1)


class MLPClassifier:
    """One hidden ReLU layer, sigmoid output, binary cross-entropy, Adam (METHOD 6).

    The loss is ``BCEWithLogitsLoss`` on the pre-sigmoid output: the same binary cross-entropy as
    sigmoid + ``BCELoss`` but computed stably (no ``log(0)`` for saturated outputs). Features are
    standardised with the training split's mean and standard deviation (a zero deviation becomes
    1), stored in the model. Weights are initialised as torch's ``nn.Linear`` default and batches
    shuffled every epoch, both from a ``torch.Generator`` seeded with ``random_state``; training
    runs with ``torch_threads`` threads and deterministic algorithms, so a retrain with the same
    data and seed gives bit-identical weights.

    ``history_[e]["train_loss"]`` is the mean of the mini-batch losses during epoch ``e``
    (weighted by batch size); ``"val_loss"`` is the loss on the validation set after the epoch.
    """

    kind = "mlp"

    def __init__(self, hidden_units: int, learning_rate: float = 0.01, epochs: int = 60,
                 batch_size: int = 128, torch_threads: int = 1, random_state: int = 0):
        self.hidden_units = int(hidden_units)
        self.learning_rate = float(learning_rate)
        self.epochs = int(epochs)
        self.batch_size = int(batch_size)
        self.torch_threads = int(torch_threads)
        self.random_state = _check_random_state(random_state)
        if min(self.hidden_units, self.epochs, self.batch_size, self.torch_threads) < 1:
            raise ValueError("hidden_units, epochs, batch_size and torch_threads must be >= 1")
        self.network_ = None
        self.history_: list[dict] = []

    def params(self) -> dict[str, Any]:
        """Hyper-parameters as a plain dict (what ``save_model`` and MLflow record)."""
        return {"kind": self.kind, "hidden_units": self.hidden_units,
                "learning_rate": self.learning_rate, "epochs": self.epochs,
                "batch_size": self.batch_size, "torch_threads": self.torch_threads,
                "random_state": self.random_state}

    @property
    def n_features_in_(self) -> int:
        self._check_fitted()
        return int(self.network_.mean.shape[0])

    def fit(self, X, y, X_val=None, y_val=None) -> "MLPClassifier":
        """Train on ``X[n, d]``, ``y[n]``; with ``X_val``, ``y_val`` also record validation loss."""

        X = _check_features(X)
        y = _check_labels(y, X.shape[0])
        validation = None
        if X_val is not None:
            X_val = _check_features(X_val, X.shape[1])
            validation = (X_val, _check_labels(y_val, X_val.shape[0]))
        with torch_determinism(self.torch_threads):
            generator = torch.Generator().manual_seed(self.random_state)
            network = self._initial_network(X, generator)
            self.history_ = self._train(network, X, y, validation, generator)
        self.network_ = network.eval()
        return self

    def predict_proba(self, X) -> np.ndarray:
        """``[n, 2]`` float64: ``(1 - p, p)`` with ``p`` the predicted success probability."""
        self._check_fitted()
        p = predict_with_network(self.network_, _check_features(X, self.n_features_in_),
                                 self.torch_threads)
        return np.stack([1.0 - p, p], axis=1)

    def torch_module(self):
        """The fitted ``StandardizedNetwork`` (raw features in, probability ``[n, 1]`` out)."""
        self._check_fitted()
        return self.network_

    def _initial_network(self, X: np.ndarray, generator):

        network = StandardizedNetwork(X.shape[1], self.hidden_units)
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
        optimizer = torch.optim.Adam(network.parameters(), lr=self.learning_rate)
        history = []
        n_rows = inputs.shape[0]
        for epoch in range(1, self.epochs + 1):
            network.train()
            order = torch.randperm(n_rows, generator=generator)
            loss_sum = 0.0
            for start in range(0, n_rows, self.batch_size):
                batch = order[start:start + self.batch_size]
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

    def _check_fitted(self) -> None:
        if self.network_ is None:
            raise RuntimeError("MLPClassifier is not fitted: call fit first")


def predict_with_network(network, X: np.ndarray, threads: int = 1) -> np.ndarray:
    """Success probabilities ``[n]`` (float64) of a ``StandardizedNetwork`` (or any module that
    maps ``float32[n, d]`` to ``[n, 1]`` probabilities) on ``X[n, d]``."""

    with torch_determinism(threads), torch.no_grad():
        out = network(torch.as_tensor(np.asarray(X, dtype=float), dtype=torch.float32))
    return out.reshape(-1).double().numpy()


# --------------------------------------------------------------------------------------------
# scikit-learn baselines
# --------------------------------------------------------------------------------------------

class _SklearnBaseline:
    """Shared ``fit`` / ``predict_proba`` of the scikit-learn baselines. ``history_`` holds one
    record (epoch 1) with the training and validation cross-entropy of the fitted model."""

    kind = ""

    def __init__(self, random_state: int = 0):
        self.random_state = _check_random_state(random_state)
        self.estimator_ = None
        self.history_: list[dict] = []

    def params(self) -> dict[str, Any]:
        raise NotImplementedError

    def make_estimator(self):
        raise NotImplementedError

    @property
    def n_features_in_(self) -> int:
        self._check_fitted()
        return int(self.estimator_.n_features_in_)

    def fit(self, X, y, X_val=None, y_val=None):
        X = _check_features(X)
        y = _check_labels(y, X.shape[0])
        if np.unique(y).size < 2:
            raise ValueError(f"{type(self).__name__} needs both classes in y")
        self.estimator_ = self.make_estimator().fit(X, y.astype(int))
        record = {"epoch": 1, "train_loss": _binary_cross_entropy(y, self._p1(X))}
        if X_val is not None:
            X_val = _check_features(X_val, X.shape[1])
            y_val = _check_labels(y_val, X_val.shape[0])
            record["val_loss"] = _binary_cross_entropy(y_val, self._p1(X_val))
        self.history_ = [record]
        return self

    def predict_proba(self, X) -> np.ndarray:
        """``[n, 2]`` float64: ``(1 - p, p)`` with ``p`` the predicted success probability."""
        self._check_fitted()
        p = self._p1(_check_features(X, self.n_features_in_))
        return np.stack([1.0 - p, p], axis=1)

    def _p1(self, X: np.ndarray) -> np.ndarray:
        proba = self.estimator_.predict_proba(X)
        return proba[:, list(self.estimator_.classes_).index(1)].astype(float)

    def _check_fitted(self) -> None:
        if self.estimator_ is None:
            raise RuntimeError(f"{type(self).__name__} is not fitted: call fit first")


class LogisticBaseline(_SklearnBaseline):
    """``StandardScaler`` then L2 ``LogisticRegression(C)`` in one scikit-learn ``Pipeline``."""

    kind = "logistic"

    def __init__(self, C: float = 1.0, max_iter: int = 1000, random_state: int = 0):
        super().__init__(random_state)
        self.C = float(C)
        self.max_iter = int(max_iter)

    def params(self) -> dict[str, Any]:
        return {"kind": self.kind, "C": self.C, "max_iter": self.max_iter,
                "random_state": self.random_state}

    def make_estimator(self):
        from sklearn.linear_model import LogisticRegression
        from sklearn.pipeline import Pipeline
        from sklearn.preprocessing import StandardScaler

        return Pipeline([("scaler", StandardScaler()),
                         ("logistic", LogisticRegression(C=self.C, max_iter=self.max_iter,
                                                         random_state=self.random_state))])


class GradientBoostingBaseline(_SklearnBaseline):
    """scikit-learn ``GradientBoostingClassifier`` (log-loss, depth-limited trees)."""

    kind = "gbm"

    def __init__(self, n_estimators: int = 200, max_depth: int = 3, learning_rate: float = 0.1,
                 random_state: int = 0):
        super().__init__(random_state)
        self.n_estimators = int(n_estimators)
        self.max_depth = int(max_depth)
        self.learning_rate = float(learning_rate)

    def params(self) -> dict[str, Any]:
        return {"kind": self.kind, "n_estimators": self.n_estimators,
                "max_depth": self.max_depth, "learning_rate": self.learning_rate,
                "random_state": self.random_state}

    def make_estimator(self):
        from sklearn.ensemble import GradientBoostingClassifier

        return GradientBoostingClassifier(n_estimators=self.n_estimators,
                                          max_depth=self.max_depth,
                                          learning_rate=self.learning_rate,
                                          random_state=self.random_state)


class HistGradientBoostingBaseline(_SklearnBaseline):
    """scikit-learn ``HistGradientBoostingClassifier`` (log-loss, binned features, leaf-limited
    trees, no early stopping: every iteration is kept). The model of the selector
    ``interaction_gbm`` (``selectors.interaction_gbm``), not one of ``training.models``."""

    kind = "hgb"

    def __init__(self, max_iter: int = 200, learning_rate: float = 0.05,
                 max_leaf_nodes: int = 15, l2_regularization: float = 0.0,
                 random_state: int = 0):
        super().__init__(random_state)
        self.max_iter = int(max_iter)
        self.learning_rate = float(learning_rate)
        self.max_leaf_nodes = int(max_leaf_nodes)
        self.l2_regularization = float(l2_regularization)

    def params(self) -> dict[str, Any]:
        return {"kind": self.kind, "max_iter": self.max_iter,
                "learning_rate": self.learning_rate, "max_leaf_nodes": self.max_leaf_nodes,
                "l2_regularization": self.l2_regularization, "random_state": self.random_state}

    def make_estimator(self):
        from sklearn.ensemble import HistGradientBoostingClassifier

        return HistGradientBoostingClassifier(max_iter=self.max_iter,
                                              learning_rate=self.learning_rate,
                                              max_leaf_nodes=self.max_leaf_nodes,
                                              l2_regularization=self.l2_regularization,
                                              early_stopping=False,
                                              random_state=self.random_state)


_BASELINE_CLASSES = {"logistic": LogisticBaseline, "gbm": GradientBoostingBaseline,
                     "hgb": HistGradientBoostingBaseline}


def make_model(kind: str, n_vehicles: int, training_config: Mapping[str, Any], random_state: int):
    """Build an unfitted model of ``kind`` (``mlp`` | ``logistic`` | ``gbm``) from the config's
    ``training`` section; the MLP's width is ``training_config["mlp"]["hidden_units"][str(N)]``."""
    if kind not in MODEL_KINDS:
        raise ValueError(f"model kind must be one of {MODEL_KINDS}, got {kind!r}")
    section = training_config[kind]
    if kind == "mlp":
        hidden = section["hidden_units"]
        if str(n_vehicles) not in hidden:
            raise KeyError(f"training.mlp.hidden_units has no entry for N = {n_vehicles}")
        return MLPClassifier(hidden_units=int(hidden[str(n_vehicles)]),
                             learning_rate=float(section["learning_rate"]),
                             epochs=int(section["epochs"]), batch_size=int(section["batch_size"]),
                             torch_threads=int(section["torch_threads"]),
                             random_state=random_state)
    if kind == "logistic":
        return LogisticBaseline(C=float(section["C"]), random_state=random_state)
    return GradientBoostingBaseline(n_estimators=int(section["n_estimators"]),
                                    max_depth=int(section["max_depth"]),
                                    learning_rate=float(section["learning_rate"]),
                                    random_state=random_state)


# --------------------------------------------------------------------------------------------
# Save / load
# --------------------------------------------------------------------------------------------

def save_model(model, path) -> Path:
    """Write a fitted model to ``path`` (suffix ``.pt`` for the MLP, ``.skops`` for the
    baselines), atomically. Returns the path."""
    path = Path(path)
    expected = MODEL_FILE_SUFFIXES.get(getattr(model, "kind", ""))
    if expected is None:
        raise TypeError(f"cannot save {type(model).__name__}: not a safeinit model")
    if path.suffix != expected:
        raise ValueError(f"a {model.kind} model is saved to a '{expected}' file, got {path}")
    if isinstance(model, MLPClassifier):
        _write_atomically(path, lambda tmp: _save_mlp(model, tmp))
    else:
        _write_atomically(path, lambda tmp: _save_sklearn(model, tmp))
    return path


def load_model(path):
    """Read a model written by ``save_model``; ``ModelFileError`` (naming the file) when it is
    missing, corrupted, of an unknown format or inconsistent."""
    path = Path(path)
    if not path.is_file():
        raise ModelFileError(path, "no such file")
    if path.suffix == ".pt":
        return _load_mlp(path)
    if path.suffix == ".skops":
        return _load_sklearn(path)
    raise ModelFileError(path, "unknown suffix (expected .pt or .skops)")


def _write_atomically(path: Path, write: Callable[[str], None]) -> None:
    """``write(tmp)`` a temporary file beside ``path``, then rename it onto ``path``."""
    with atomic_path(path) as tmp:
        write(str(tmp))


def _save_mlp(model: MLPClassifier, tmp: str) -> None:
    import io

    network = model.torch_module()
    weights = {name: tensor.detach().clone() for name, tensor in network.state_dict().items()
               if name not in ("mean", "std")}
    config = dict(model.params(), n_features=model.n_features_in_)
    # saved through a buffer: torch names the archive after the file it writes to (here a random
    # temp name), a buffer gets the fixed name "archive", so equal models give equal bytes
    payload = {"format": MLP_FILE_FORMAT, "config": config, "state_dict": weights,
               "scaler_mean": network.mean.detach().clone(),
               "scaler_std": network.std.detach().clone(),
               "history": [dict(record) for record in model.history_]}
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


def _load_mlp(path: Path) -> MLPClassifier:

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
        model = MLPClassifier(**{key: config[key] for key in
                                 ("hidden_units", "learning_rate", "epochs", "batch_size",
                                  "torch_threads", "random_state")})
        n_features = int(config["n_features"])
        network = StandardizedNetwork(n_features, model.hidden_units)
        _check_mlp_tensors(payload, network)
        network.load_state_dict(dict(payload["state_dict"], mean=payload["scaler_mean"],
                                     std=payload["scaler_std"]))
    except ModelFileError:
        raise
    except (KeyError, TypeError, ValueError, RuntimeError) as error:
        raise ModelFileError(path, f"inconsistent content ({type(error).__name__}: {error})") \
            from error
    model.network_ = network.eval()
    model.history_ = [dict(record) for record in payload.get("history", [])]
    return model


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


def _save_sklearn(model: _SklearnBaseline, tmp: str) -> None:
    import skops.io

    model._check_fitted()
    data = skops.io.dumps({"format": SKLEARN_FILE_FORMAT, "config": model.params(),
                           "history": [dict(record) for record in model.history_],
                           "estimator": model.estimator_})
    Path(tmp).write_bytes(_with_skops_checksum(deterministic_skops(data)))


def _skops_members_checksum(archive) -> str:
    """SHA-256 over the (name, bytes) of every member of an open ``zipfile.ZipFile``."""
    digest = hashlib.sha256()
    for name in sorted(archive.namelist()):
        content = archive.read(name)
        digest.update(f"{name}\0{len(content)}\0".encode())
        digest.update(content)
    return digest.hexdigest()


def _with_skops_checksum(data: bytes) -> bytes:
    import io
    import zipfile

    out = io.BytesIO(data)
    with zipfile.ZipFile(out, "a") as archive:
        archive.comment = SKOPS_CHECKSUM_PREFIX + _skops_members_checksum(archive).encode()
    return out.getvalue()


def _check_skops_checksum(path: Path) -> None:
    import zipfile

    try:
        with zipfile.ZipFile(path) as archive:
            comment = archive.comment
            actual = _skops_members_checksum(archive)
    except Exception as error:  # noqa: BLE001 - zip damage of any kind
        raise ModelFileError(path, f"is damaged or not a safeinit model file (not a readable "
                                   f"zip archive: {type(error).__name__}: {error})") from None
    if not comment.startswith(SKOPS_CHECKSUM_PREFIX):
        raise ModelFileError(path, "has no checksum (written by an older safeinit or not a "
                                   "safeinit model file)")
    if comment[len(SKOPS_CHECKSUM_PREFIX):].decode("ascii", "replace") != actual:
        raise ModelFileError(path, "content does not match its checksum (damaged or edited)")


def _zero_padding_npy(content: bytes) -> bytes:
    """A ``.npy`` member with the padding bytes of a structured dtype set to zero.

    A fitted tree's node array has 7 padding bytes per node that hold whatever memory was there;
    they carry no value but would make equal models differ byte for byte."""
    import io

    array = np.load(io.BytesIO(content), allow_pickle=False)
    if array.dtype.names is None:
        return content
    # a fresh zero buffer (np.zeros_like leaves the padding of structured dtypes uninitialised)
    clean = np.frombuffer(bytearray(array.size * array.dtype.itemsize),
                          dtype=array.dtype).reshape(array.shape)
    for name in array.dtype.names:
        clean[name] = array[name]
    out = io.BytesIO()
    np.save(out, clean, allow_pickle=False)
    return out.getvalue()


def deterministic_skops(data: bytes) -> bytes:
    """The skops archive ``data`` re-packed so that equal models give equal bytes.

    skops names every object by its ``id()`` (the ``__id__`` fields of ``schema.json`` and the
    ``<id>.npy`` member names) and stamps members with the current time. Here every id is renumbered
    1, 2, ... in the order the schema first mentions it (one map for both, so shared objects stay
    shared; 0 is avoided because skops treats it as "no id"), and members are written in name
    order with a fixed time stamp. Plain JSON values (``is_json`` nodes: strings, numbers) get a
    new id at every occurrence: whether two equal strings are one Python object (interning)
    differs between a fitted and a reloaded model, and for immutable values it does not matter.
    The content skops reads back is unchanged.
    """
    import io
    import itertools
    import json
    import zipfile

    with zipfile.ZipFile(io.BytesIO(data)) as source:
        members = {info.filename: (info, source.read(info)) for info in source.infolist()}
    schema = json.loads(members["schema.json"][1])
    ids: dict[int, int] = {}

    counter = itertools.count(1)

    def renumber(old: int) -> int:
        if old not in ids:
            ids[old] = next(counter)
        return ids[old]

    def walk(node):
        if isinstance(node, list):
            return [walk(item) for item in node]
        if not isinstance(node, dict):
            return node
        out = {}
        for key, value in node.items():
            if key == "__id__" and isinstance(value, int) and not isinstance(value, bool):
                out[key] = next(counter) if node.get("is_json") is True else renumber(value)
            elif key == "file" and isinstance(value, str) and value.split(".")[0].isdigit():
                stem, _, suffix = value.partition(".")
                out[key] = f"{renumber(int(stem))}.{suffix}"
            else:
                out[key] = walk(value)
        return out

    schema = walk(schema)
    renamed = {"schema.json": json.dumps(schema, indent=2).encode()}
    for name, (_, content) in members.items():
        if name != "schema.json":
            stem, _, suffix = name.partition(".")
            if not stem.isdigit() or int(stem) not in ids:
                raise ValueError(f"unexpected member {name!r} in a skops archive")
            renamed[f"{ids[int(stem)]}.{suffix}"] = _zero_padding_npy(content) \
                if suffix == "npy" else content
    compression = members["schema.json"][0].compress_type
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as target:
        for name in sorted(renamed):
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = compression
            info.external_attr = 0o644 << 16
            target.writestr(info, renamed[name])
    return out.getvalue()


def _load_sklearn(path: Path) -> _SklearnBaseline:
    import skops.io

    _check_skops_checksum(path)
    try:
        untrusted = skops.io.get_untrusted_types(file=path)
    except Exception as error:  # noqa: BLE001
        raise ModelFileError(path, f"cannot be read as a skops file ({type(error).__name__}: "
                                   f"{error})") from error
    refused = sorted(set(untrusted) - set(SKOPS_TRUSTED_TYPES))
    if refused:
        raise ModelFileError(path, f"holds types outside the allow-list: {refused}")
    try:
        payload = skops.io.load(path, trusted=list(untrusted))
    except Exception as error:  # noqa: BLE001
        raise ModelFileError(path, f"cannot be loaded ({type(error).__name__}: {error})") \
            from error
    if not isinstance(payload, dict) or payload.get("format") != SKLEARN_FILE_FORMAT:
        raise ModelFileError(path, f"not a {SKLEARN_FILE_FORMAT} model file")
    try:
        config = dict(payload["config"])
        cls = _BASELINE_CLASSES[config.pop("kind")]
        model = cls(**config)
        estimator = payload["estimator"]
        if type(estimator) is not type(model.make_estimator()):
            raise TypeError(f"estimator is a {type(estimator).__name__}")
        if not hasattr(estimator, "n_features_in_") or list(estimator.classes_) != [0, 1]:
            raise ValueError("estimator is not a fitted binary classifier")
    except (KeyError, TypeError, ValueError) as error:
        raise ModelFileError(path, f"inconsistent content ({type(error).__name__}: {error})") \
            from error
    model.estimator_ = estimator
    model.history_ = [dict(record) for record in payload.get("history", [])]
    return model
