"""Classifiers of run success as scikit-learn estimators, their metrics, and safe save/load.

``X`` is ``[n, d]`` (``d = 5N`` or ``6N``, see features.py), ``y`` is ``[n]`` of 0/1 (1: the run
succeeded); ``predict_proba(X)[:, 1]`` is the probability of success.

The models (``make_model(kind, ...)``, ``kind`` in :data:`MODEL_KINDS`):

- ``mlp``: :class:`TorchMLPClassifier`, the paper's network (METHOD 6) in torch;
- ``logistic``: :func:`logistic_baseline`, a plain scikit-learn ``Pipeline`` (``StandardScaler``,
  ``LogisticRegression``);
- ``gbm``: :func:`gradient_boosting_baseline`, a plain scikit-learn
  ``GradientBoostingClassifier``.

The estimator convention (every classifier of this package follows it; a new one, e.g. a set
network, too):

- ``class Name(ClassifierMixin, BaseEstimator)``; ``__init__`` takes keyword arguments with
  defaults and only stores each under its own name (no validation, no coercion: ``clone``,
  ``get_params`` / ``set_params`` and ``GridSearchCV`` rely on it); ``fit`` validates them.
- ``fit(X, y) -> self`` with nothing else: a held-out validation split is a hyper-parameter,
  ``validation_fraction`` (0: none), drawn inside ``fit`` by :func:`validation_split` from
  ``random_state``; such an estimator says so with the class attribute ``splits_in_fit = True``
  (scikit-learn's own ``validation_fraction``, e.g. of gradient boosting, is early stopping and
  does not count).
- ``random_state`` is a non-negative int (``None`` is refused: every result is reproducible). The
  validation split is ``train_val_split(n, validation_fraction, np.random.default_rng(random_state))``
  and torch's draws (initial weights, batch order) come from
  ``torch.Generator().manual_seed(random_state)``; the pipeline derives ``random_state`` from the
  config seed with ``SeedSequence`` (``safeinit.core.seeding.integer_seed``).
- After ``fit``: ``classes_`` (the sorted labels; binary classifiers declare
  ``classifier_tags.multi_class = False`` in ``__sklearn_tags__``), ``n_features_in_``,
  ``loss_curve_`` (per-epoch mean training loss) and ``validation_loss_curve_`` (per-epoch loss on
  the validation rows; empty without them), both binary cross-entropy in nats, ``n_iter_``.
- ``predict_proba(X) -> [n, 2]`` float64 (columns in ``classes_`` order),
  ``decision_function(X) -> [n]`` (the logit of class ``classes_[1]``), ``predict(X)``.

The per-epoch history that training reports and the files keep, ``[{"epoch": 1-based int,
"train_loss": float, "val_loss": float (only with validation rows)}]``, is
:func:`loss_history`: the loss curves of an estimator that has them, one record of the fitted
model's cross-entropy on the training and validation rows for the scikit-learn baselines.
:func:`fit_on_split` fits any of them on a given split (the network splits inside ``fit``, the
baselines are fitted on the training rows) and returns that history.

Files (``save_model`` / ``load_model``; ``read_model_file`` also returns the history), chosen by
suffix, both written atomically (temp file in the same folder, then ``os.replace``); only
classifiers of 0/1 labels (``classes_ == [0, 1]``) are saved:

- ``.pt`` (MLP): ``torch.save`` of a dict of tensors and plain Python values
  (``state_dict``, ``scaler_mean``, ``scaler_std``, ``config``, ``history``, ``format``), read back
  with ``torch.load(weights_only=True)``: no arbitrary pickle is ever executed. The dict also
  holds ``checksum_sha256`` over every tensor and value (:func:`mlp_checksum`), verified on load.
  ``config`` holds the network's hyper-parameters and ``n_features``, not ``validation_fraction``
  (a loaded network has the default, 0; its history shows whether it was validated).
- ``.skops`` (baselines): ``skops.io`` (a zip of JSON and numpy arrays, no pickle) of
  ``{format, config, history, estimator}``, loaded with an explicit allow-list of types
  (``SKOPS_TRUSTED_TYPES``); a file that needs any other type is refused. skops is what MLflow
  itself uses for scikit-learn models. The zip comment holds a SHA-256 of every member
  (``safeinit-sha256:<hex>``), verified before skops reads the file.

No file names a safeinit class (the ``.pt`` holds tensors and builtins, the ``.skops`` only
scikit-learn types), and MLflow registers these very files behind a pyfunc whose loader calls
:func:`load_model` (``safeinit.tracking``): files written before the estimators became
scikit-learn estimators (same formats) load unchanged.

Both files are byte-reproducible: saving an equal model again gives the same bytes (see
``deterministic_skops``), so a file checksum tells a changed model from a re-saved one.

A missing, corrupted, edited or inconsistent file raises ``ModelFileError`` naming the file and
the remedy (delete it, or ``python -m safeinit.pipeline.verify OUTPUT_DIR --delete``, then rerun).
"""

from __future__ import annotations

import hashlib
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from safeinit.core.io import DataFileError, atomic_path
from safeinit.core.portable import check_portable_kernels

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
#: the step names of the logistic baseline's pipeline
LOGISTIC_STEPS = ("scaler", "logistic")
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


def validation_split(n: int, fraction: float, random_state: int) -> tuple[np.ndarray, np.ndarray]:
    """The split that ``fit`` of an estimator with ``validation_fraction`` and ``random_state``
    holds out: :func:`train_val_split` with ``np.random.default_rng(random_state)``."""
    return train_val_split(n, fraction, np.random.default_rng(_check_random_state(random_state)))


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


def check_int_params(estimator, names) -> None:
    """``ValueError`` naming the first of the ``names`` attributes of ``estimator`` that is not
    an int (a bool is not) >= 1 (the networks' hyper-parameter checks)."""
    for name in names:
        value = getattr(estimator, name)
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{name} must be an int >= 1, got {value!r}")


#: the hyper-parameters a ``.pt`` file records, in the order it records them
MLP_FILE_PARAMS = {"hidden_units": int, "learning_rate": float, "epochs": int, "batch_size": int,
                   "torch_threads": int, "random_state": int}


# --------------------------------------------------------------------------------------------
# scikit-learn baselines, the models of the config, fitting on a split
# --------------------------------------------------------------------------------------------

def logistic_baseline(C=1.0, max_iter=1000, random_state=0):
    """Unfitted ``Pipeline([("scaler", StandardScaler()), ("logistic", LogisticRegression(C,
    max_iter, random_state))])``: L2 logistic regression on standardised features."""
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import StandardScaler

    return Pipeline([(LOGISTIC_STEPS[0], StandardScaler()),
                     (LOGISTIC_STEPS[1], LogisticRegression(C=C, max_iter=max_iter,
                                                            random_state=random_state))])


def gradient_boosting_baseline(n_estimators=200, max_depth=3, learning_rate=0.1,
                               random_state=0):
    """Unfitted scikit-learn ``GradientBoostingClassifier`` (log-loss, depth-limited trees)."""
    from sklearn.ensemble import GradientBoostingClassifier

    return GradientBoostingClassifier(n_estimators=n_estimators, max_depth=max_depth,
                                      learning_rate=learning_rate, random_state=random_state)


def hist_gradient_boosting_baseline(max_iter=200, learning_rate=0.05, max_leaf_nodes=15,
                                    l2_regularization=0.0, random_state=0):
    """Unfitted scikit-learn ``HistGradientBoostingClassifier`` (log-loss, binned features,
    leaf-limited trees, no early stopping: every iteration is kept). Kind ``hgb``: the model of the
    selector ``interaction_gbm`` (``selectors.interaction_gbm``), not one of ``training.models``."""
    from sklearn.ensemble import HistGradientBoostingClassifier

    return HistGradientBoostingClassifier(max_iter=max_iter, learning_rate=learning_rate,
                                          max_leaf_nodes=max_leaf_nodes,
                                          l2_regularization=l2_regularization,
                                          early_stopping=False, random_state=random_state)


def model_kind(model) -> str:
    """``"mlp"``, ``"logistic"`` or ``"gbm"`` of a model :func:`make_model` builds, ``"hgb"`` of
    :func:`hist_gradient_boosting_baseline` (fitted or not); ``TypeError`` for anything else."""
    from sklearn.ensemble import GradientBoostingClassifier, HistGradientBoostingClassifier
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import StandardScaler

    torch_mlp = sys.modules.get(f"{__package__}.mlp")  # no instance unless it is imported
    if torch_mlp is not None and isinstance(model, torch_mlp.TorchMLPClassifier):
        return "mlp"
    if type(model) is GradientBoostingClassifier:
        return "gbm"
    if type(model) is HistGradientBoostingClassifier:
        return "hgb"
    if type(model) is Pipeline and tuple(name for name, _ in model.steps) == LOGISTIC_STEPS \
            and type(model.steps[0][1]) is StandardScaler \
            and type(model.steps[1][1]) is LogisticRegression:
        return "logistic"
    raise TypeError(f"{type(model).__name__} is not a safeinit model (a TorchMLPClassifier, the "
                    "logistic_baseline pipeline, a GradientBoostingClassifier or a "
                    "HistGradientBoostingClassifier)")


def loss_history(model, X_train=None, y_train=None, X_val=None, y_val=None) -> list[dict]:
    """Per-epoch records ``{"epoch", "train_loss", "val_loss"?}`` (binary cross-entropy, nats) of
    a fitted classifier.

    An estimator with ``loss_curve_`` (the torch network) gives its own curves (the data
    arguments are not used). Any other fitted binary classifier gives one record, epoch 1: the
    cross-entropy of ``predict_proba`` on the training rows and, when given and non-empty, on the
    validation rows."""
    if hasattr(model, "loss_curve_"):
        validation = list(getattr(model, "validation_loss_curve_", []) or [])
        if validation and len(validation) != len(model.loss_curve_):
            raise ValueError("validation_loss_curve_ and loss_curve_ differ in length")
        history = []
        for index, train_loss in enumerate(model.loss_curve_):
            record = {"epoch": index + 1, "train_loss": train_loss}
            if validation:
                record["val_loss"] = validation[index]
            history.append(record)
        return history
    if X_train is None or y_train is None:
        raise ValueError(f"the loss of a {type(model).__name__} needs its training rows")

    def loss(X, y):
        positive = np.asarray(model.classes_)[1]
        return _binary_cross_entropy((np.asarray(y) == positive).astype(float),
                                     model.predict_proba(X)[:, 1].astype(float))

    record = {"epoch": 1, "train_loss": loss(X_train, y_train)}
    if X_val is not None and len(X_val):
        record["val_loss"] = loss(X_val, y_val)
    return [record]


def fit_on_split(model, X, y, train_idx, val_idx) -> list[dict]:
    """Fit ``model`` on rows ``train_idx`` of ``X``, ``y``, with ``val_idx`` held out; return
    :func:`loss_history`.

    An estimator with ``splits_in_fit = True`` gets all rows and draws the split itself: it must
    be exactly this one (``validation_split(len(y), validation_fraction, random_state)``), else
    ``ValueError``. Any other estimator is fitted on the training rows. Raises
    ``safeinit.core.portable.PortableKernelsError`` first if numpy or OpenBLAS runs other kernels
    than the pinned ones (the baselines' solvers use them)."""
    check_portable_kernels()
    X, y = np.asarray(X), np.asarray(y)
    train_idx, val_idx = np.asarray(train_idx), np.asarray(val_idx)
    if getattr(model, "splits_in_fit", False) is True:
        params = model.get_params(deep=False)
        own = validation_split(len(y), float(params["validation_fraction"]),
                               params["random_state"])
        if not (np.array_equal(own[0], train_idx) and np.array_equal(own[1], val_idx)):
            raise ValueError(
                f"{type(model).__name__}(validation_fraction={params['validation_fraction']}, "
                f"random_state={params['random_state']}) holds out other rows than the given "
                "split; build it with the split's fraction and seed")
        model.fit(X, y)
    else:
        model.fit(X[train_idx], y[train_idx])
    return loss_history(model, X[train_idx], y[train_idx], X[val_idx], y[val_idx])


# --------------------------------------------------------------------------------------------
# Save / load
# --------------------------------------------------------------------------------------------

@dataclass
class SavedModel:
    """What a model file holds: the fitted ``model`` (as :func:`make_model` builds it), its
    ``kind``, the per-epoch ``history`` (:func:`loss_history`) and the recorded ``config``
    (hyper-parameters, ``kind``; for the MLP also ``n_features``)."""

    model: Any
    kind: str
    history: list = field(default_factory=list)
    config: dict = field(default_factory=dict)


def model_file_config(model) -> dict[str, Any]:
    """The hyper-parameters a file records for ``model``, as plain values: ``{"kind", ...}``
    (MLP: :data:`MLP_FILE_PARAMS`; logistic: ``C``, ``max_iter``, ``random_state``; gbm:
    ``n_estimators``, ``max_depth``, ``learning_rate``, ``random_state``)."""
    kind = model_kind(model)

    def plain(cast, value):
        return None if value is None else cast(value)

    if kind == "mlp":
        params = model.get_params(deep=False)
        return {"kind": kind, **{name: plain(cast, params[name])
                                 for name, cast in MLP_FILE_PARAMS.items()}}
    if kind == "logistic":
        logistic = model.named_steps[LOGISTIC_STEPS[1]]
        return {"kind": kind, "C": plain(float, logistic.C),
                "max_iter": plain(int, logistic.max_iter),
                "random_state": plain(int, logistic.random_state)}
    if kind == "hgb":
        return {"kind": kind, "max_iter": plain(int, model.max_iter),
                "learning_rate": plain(float, model.learning_rate),
                "max_leaf_nodes": plain(int, model.max_leaf_nodes),
                "l2_regularization": plain(float, model.l2_regularization),
                "random_state": plain(int, model.random_state)}
    return {"kind": kind, "n_estimators": plain(int, model.n_estimators),
            "max_depth": plain(int, model.max_depth),
            "learning_rate": plain(float, model.learning_rate),
            "random_state": plain(int, model.random_state)}


def _write_atomically(path: Path, write: Callable[[str], None]) -> None:
    """``write(tmp)`` a temporary file beside ``path``, then rename it onto ``path``."""
    with atomic_path(path) as tmp:
        write(str(tmp))


def _save_sklearn(model, history: list[dict], tmp: str) -> None:
    import skops.io

    data = skops.io.dumps({"format": SKLEARN_FILE_FORMAT, "config": model_file_config(model),
                           "history": history, "estimator": model})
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


def _load_sklearn(path: Path) -> SavedModel:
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
        kind = config["kind"]
        if kind not in ("logistic", "gbm", "hgb"):
            raise ValueError(f"kind {kind!r} is not a scikit-learn baseline")
        estimator = payload["estimator"]
        if model_kind(estimator) != kind:
            raise TypeError(f"estimator is a {type(estimator).__name__}, not a {kind} model")
        if not hasattr(estimator, "n_features_in_") or list(estimator.classes_) != [0, 1]:
            raise ValueError("estimator is not a fitted binary classifier")
    except (KeyError, TypeError, ValueError, AttributeError) as error:
        raise ModelFileError(path, f"inconsistent content ({type(error).__name__}: {error})") \
            from error
    history = [dict(record) for record in payload.get("history", [])]
    return SavedModel(model=estimator, kind=kind, history=history, config=config)
