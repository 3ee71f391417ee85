"""Build, save and load a model by its kind: the one place that knows which module implements
which kind (``mlp``: :mod:`safeinit.models.mlp`; the set network:
:mod:`safeinit.models.set_network`; the scikit-learn baselines: :mod:`safeinit.models.base`).

The torch modules and scikit-learn are imported on first use (a process that touches no network,
such as the baselines' training or the tables, does not pay for importing torch; one that loads
a model does not pay for scikit-learn's validation helpers).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from safeinit.models.base import (MLP_FILE_FORMAT, MODEL_FILE_SUFFIXES, MODEL_KINDS,
                                  ModelFileError, SavedModel,
                                  _load_sklearn, _save_sklearn, _write_atomically,
                                  gradient_boosting_baseline, logistic_baseline, loss_history,
                                  model_kind)


def make_model(kind: str, n_vehicles: int, training_config: Mapping[str, Any], random_state: int):
    """Build an unfitted model of ``kind`` (``mlp`` | ``logistic`` | ``gbm``) from the config's
    ``training`` section; the MLP's width is ``training_config["mlp"]["hidden_units"][str(N)]``
    and its ``validation_fraction`` is ``training_config["validation_fraction"]`` (0 if absent)."""
    if kind not in MODEL_KINDS:
        raise ValueError(f"model kind must be one of {MODEL_KINDS}, got {kind!r}")
    section = training_config[kind]
    if kind == "mlp":
        from safeinit.models.mlp import TorchMLPClassifier  # lazy: torch

        hidden = section["hidden_units"]
        if str(n_vehicles) not in hidden:
            raise KeyError(f"training.mlp.hidden_units has no entry for N = {n_vehicles}")
        return TorchMLPClassifier(
            hidden_units=int(hidden[str(n_vehicles)]),
            learning_rate=float(section["learning_rate"]), epochs=int(section["epochs"]),
            batch_size=int(section["batch_size"]), torch_threads=int(section["torch_threads"]),
            validation_fraction=float(training_config.get("validation_fraction", 0.0)),
            random_state=random_state)
    if kind == "logistic":
        return logistic_baseline(C=float(section["C"]), random_state=random_state)
    return gradient_boosting_baseline(n_estimators=int(section["n_estimators"]),
                                      max_depth=int(section["max_depth"]),
                                      learning_rate=float(section["learning_rate"]),
                                      random_state=random_state)


def save_model(model, path, history=None) -> Path:
    """Write a fitted model of 0/1 labels to ``path`` (suffix ``.pt`` for the MLP, ``.skops`` for
    the baselines), atomically, with its per-epoch ``history`` (:func:`loss_history`). The MLP
    records its own loss curves (a ``history`` given must equal them); for a baseline, pass the
    history that training computed (None: an empty one). Returns the path."""
    path = Path(path)
    try:
        kind = model_kind(model)
    except TypeError as error:
        raise TypeError(f"cannot save {type(model).__name__}: not a safeinit model") from error
    expected = MODEL_FILE_SUFFIXES[kind]
    if path.suffix != expected:
        raise ValueError(f"a {kind} model is saved to a '{expected}' file, got {path}")
    from sklearn.utils.validation import check_is_fitted  # lazy: scikit-learn (seconds)

    check_is_fitted(model)
    if [int(c) if isinstance(c, (int, np.integer)) else c for c in model.classes_] != [0, 1]:
        raise ValueError(f"only classifiers of 0/1 labels are saved, this one has classes "
                         f"{list(model.classes_)}")
    if kind == "mlp":
        own = loss_history(model)
        if history is not None and [dict(r) for r in history] != own:
            raise ValueError("the history given differs from the network's loss curves")
        from safeinit.models.mlp import save_mlp  # lazy: torch

        save_mlp(model, own, path)
    else:
        records = [dict(record) for record in (history or [])]
        _write_atomically(path, lambda tmp: _save_sklearn(model, records, tmp))
    return path


def read_model_file(path) -> SavedModel:
    """Read a file written by :func:`save_model`: model, kind, history and config.
    ``ModelFileError`` (naming the file) when it is missing, corrupted, of an unknown format or
    inconsistent."""
    path = Path(path)
    if not path.is_file():
        raise ModelFileError(path, "no such file")
    if path.suffix == ".pt":
        from safeinit.models.mlp import load_mlp  # lazy: torch

        return load_mlp(path)
    if path.suffix == ".skops":
        return _load_sklearn(path)
    raise ModelFileError(path, "unknown suffix (expected .pt or .skops)")


def load_scoring_model(path):
    """The model of a file for scoring only, read with numpy alone (no torch, scikit-learn or
    skops: seconds of imports an online call does not pay): a histogram-boosting ensemble as its
    compiled arrays (:func:`safeinit.models.tree_scoring.read_ensemble_file`, the same scores),
    a set network or the paper's MLP as their scorers (:mod:`safeinit.models.numpy_weights`: the
    set network's scores the same bits, the MLP's logits the same bits and its probabilities
    within one float32 ulp); any other model by :func:`load_model`."""
    path = Path(path)
    if path.suffix == ".skops" and path.is_file():
        from safeinit.models.tree_scoring import read_ensemble_file  # lazy: numba

        compiled = read_ensemble_file(path)
        if compiled is not None:
            return compiled
    if path.suffix == ".pt" and path.is_file():
        from safeinit.models import numpy_weights  # lazy: numba

        found = numpy_weights.read_format(path)
        if found == numpy_weights.SET_NETWORK_FORMAT:
            return numpy_weights.read_set_network(path)
        if found == MLP_FILE_FORMAT:
            return numpy_weights.read_mlp(path)
    return load_model(path)


#: the kind of each scorer class :func:`load_scoring_model` returns, by (module, class)
_SCORER_KINDS = {("tree_scoring", "CompiledClassifier"): "hgb",
                 ("numpy_weights", "MLPScorer"): "mlp",
                 ("numpy_weights", "SetNetworkScorer"): "set_net",
                 ("set_network", "SetNetworkRanker"): "set_net"}


def loaded_kind(model) -> str:
    """The kind of a model :func:`load_scoring_model` or :func:`load_model` returns:
    :func:`model_kind`'s, ``"hgb"`` of a compiled ensemble, ``"set_net"`` of a set network."""
    for (module, name), kind in _SCORER_KINDS.items():
        owner = sys.modules.get(f"{__package__}.{module}")  # no instance unless it is imported
        if owner is not None and isinstance(model, getattr(owner, name)):
            return kind
    return model_kind(model)


def load_model(path):
    """The fitted model of a file written by :func:`save_model` (see :func:`read_model_file`), or
    the set network of a file written by :func:`safeinit.models.set_network.save_set_network` (the
    selector ``set_net``; the MLflow pyfunc of its registered version loads it through here)."""
    path = Path(path)
    if path.suffix == ".pt" and path.is_file():
        from safeinit.models.set_network import is_set_network_file, load_set_network  # lazy: torch

        if is_set_network_file(path):
            return load_set_network(path)
    return read_model_file(path).model
