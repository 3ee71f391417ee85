"""Wrote the model files of this folder with safeinit before its estimators became scikit-learn
estimators (commit aa91964, the old API: ``MLPClassifier(...).fit(X_tr, y_tr, X_val, y_val)``,
``LogisticBaseline``, ``GradientBoostingBaseline``), the way ``training.train_classifier`` then
trained: split with ``train_val_split(n, 0.2, np.random.default_rng(seed))``, fit on the training
rows with the validation rows passed to ``fit``, ``save_model``. ``probe_proba.npz`` holds each
model's ``predict_proba`` of ``probe_X``. It runs only against that old code (kept as the record
of how the files were made):

    git archive aa91964 src | tar -x -C /tmp/old
    PYTHONPATH=/tmp/old/src python tests/data/old_models/generate.py tests/data/old_models

tests/models/test_estimators.py retrains with the current code and compares.
"""
import sys
from pathlib import Path

from safeinit import models

# after safeinit, which pins the CPU kernels of numpy and torch before they load
import numpy as np


def old_model_data():
    """``X[240, 6]`` on different scales, ``y`` a noisy linear rule, and ``probe_X[20, 6]``."""
    rng = np.random.default_rng(11)
    X = rng.normal(size=(260, 6)) * np.array([1.0, 3.0, 0.5, 2.0, 1.0, 5.0]) + 1.0
    y = (X[:, 0] - 0.3 * X[:, 1] + rng.normal(scale=0.5, size=260) > 0.8).astype(np.int64)
    return X[:240], y[:240], X[240:]


SEED = 21
MODELS = {"mlp": lambda: models.MLPClassifier(hidden_units=5, epochs=6, batch_size=32,
                                              random_state=SEED),
          "logistic": lambda: models.LogisticBaseline(C=0.5, random_state=SEED),
          "gbm": lambda: models.GradientBoostingBaseline(n_estimators=3, max_depth=2,
                                                         random_state=SEED)}

if __name__ == "__main__":
    out = Path(sys.argv[1])
    X, y, probe = old_model_data()
    train, val = models.train_val_split(len(y), 0.2, np.random.default_rng(SEED))
    proba = {}
    for kind, build in MODELS.items():
        model = build().fit(X[train], y[train], X[val], y[val])
        models.save_model(model, out / f"{kind}{models.MODEL_FILE_SUFFIXES[kind]}")
        proba[kind] = model.predict_proba(probe)
    np.savez(out / "probe_proba.npz", **proba)
