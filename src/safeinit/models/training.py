"""Training one success classifier of one (setting, N) from its shards: split, features, fit, score."""

import time

import numpy as np

from safeinit.datasets.run_shards import states_and_goals
from safeinit.features.paper_map import DEFAULT_REFERENCE, feature_vector
from safeinit.models.base import classification_metrics, fit_on_split, validation_split
from safeinit.models.kinds import make_model


def training_matrix(df, n, heading_encoding, reference=DEFAULT_REFERENCE):
    """Features ``X[R, 5N or 6N]`` (counter-clockwise order from ``reference``, see features.py)
    and labels ``y[R]``."""
    states, goals = states_and_goals(df, n)
    return (feature_vector(states, goals, heading_encoding, reference),
            df["label"].to_numpy(dtype=np.int64))


def train_classifier(df, n, kind, training_config, heading_encoding, random_state,
                     reference=DEFAULT_REFERENCE):
    """Fit a ``kind`` model on a data set of N-vehicle runs; hold out a validation split.

    The split is ``models.validation_split(len(y), training.validation_fraction, random_state)``
    (the network draws the same one inside ``fit``, see ``models.fit_on_split``); the loss
    history is ``models.loss_history`` (the network's loss curves, or the baseline's
    cross-entropy on the training and validation rows).

    Returns ``(model, report)``; the report holds validation metrics, the per-epoch history, the
    data set's size and success rate, and the training wall time (s).
    """
    X, y = training_matrix(df, n, heading_encoding, reference)
    train_idx, val_idx = validation_split(len(y), training_config["validation_fraction"],
                                          random_state)
    _check_both_classes(y, train_idx, val_idx, n, training_config["validation_fraction"])
    model = make_model(kind, n, training_config, random_state)
    started = time.perf_counter()
    history = fit_on_split(model, X, y, train_idx, val_idx)
    train_time = time.perf_counter() - started
    p_val = model.predict_proba(X[val_idx])[:, 1]
    metrics = classification_metrics(y[val_idx], p_val)
    report = {
        "kind": kind, "n_vehicles": n, "heading_encoding": heading_encoding,
        "reference": reference,
        "random_state": int(random_state), "validation": metrics,
        "history": history,
        "dataset": {"size": int(len(y)), "success_rate": float(y.mean()),
                    "train_size": int(len(train_idx)), "validation_size": int(len(val_idx))},
        "train_time_s": train_time,
        "validation_roc": roc_points(y[val_idx], p_val),
    }
    return model, report


def _check_both_classes(y, train_idx, val_idx, n, fraction):
    """A split without both classes gives NaN metrics and baselines that cannot fit."""
    for part, idx in (("training", train_idx), ("validation", val_idx)):
        classes = np.unique(y[idx])
        if classes.size < 2:
            held = "no runs" if classes.size == 0 else f"only {'successes' if classes[0] else 'failures'}"
            raise ValueError(
                f"config keys 'data.runs' and 'training.validation_fraction': the {part} split of "
                f"N = {n} ({len(y)} runs, validation_fraction {fraction}) holds {held}; both "
                f"classes are needed: raise data.runs[{n}] or change validation_fraction")


def roc_points(y_true, p, max_points=200):
    """Validation ROC curve ``{"fpr": [...], "tpr": [...]}``, thinned to at most ``max_points``."""
    from sklearn.metrics import roc_curve

    if len(np.unique(y_true)) < 2:
        return {"fpr": [0.0, 1.0], "tpr": [0.0, 1.0]}
    fpr, tpr, _ = roc_curve(y_true, p)
    keep = np.unique(np.linspace(0, len(fpr) - 1, min(len(fpr), max_points)).round().astype(int))
    return {"fpr": [float(v) for v in fpr[keep]], "tpr": [float(v) for v in tpr[keep]]}
