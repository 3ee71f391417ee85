"""Training time per model kind on a synthetic data set of the paper's size.

10000 runs of N vehicles drawn as in data generation (METHOD 5), the 5N (or 6N) feature vector,
and a synthetic label (a fixed random smooth rule, since no simulator is involved here), split
80 / 20; every model kind of ``config.yaml`` is trained with the config's hyper-parameters.
Prints seconds per model (``fit`` only, after a warm-up that pays torch's one-time setup) and
the validation AUC. The paper trains each model in under 30 s.

    python benchmarks/train.py [--n 4 5 6] [--rows 10000] [--config config.yaml]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from safeinit import features, models, scenarios  # noqa: E402


def synthetic_data(n: int, rows: int, config: dict, seed: int = 0):
    """Features ``[rows, 5N]`` of training-style draws and a label from a random two-layer rule
    with about 50 % successes."""
    rng = np.random.default_rng(seed)
    params = scenarios.ScenarioParams.from_config(config)
    states, goals = scenarios.training_runs(rng, n, rows, params)
    X = features.feature_vector(states, goals, config["features"]["heading_encoding"])
    z = (X - X.mean(axis=0)) / X.std(axis=0)
    score = np.tanh(z @ rng.normal(size=(X.shape[1], 8))) @ rng.normal(size=8)
    y = (score > np.median(score)).astype(int)
    return X, y


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(Path(__file__).resolve().parents[1] / "config.yaml"))
    parser.add_argument("--n", type=int, nargs="+", default=[5])
    parser.add_argument("--rows", type=int, default=10000)
    args = parser.parse_args()
    config = yaml.safe_load(Path(args.config).read_text())
    training = config["training"]
    warm_up = models.TorchMLPClassifier(hidden_units=2, epochs=1, random_state=0)
    start = time.perf_counter()
    warm_up.fit(np.zeros((8, 2)), np.array([0, 1] * 4))
    print(f"torch first-call setup (excluded below): {time.perf_counter() - start:.2f} s")
    print(f"{'N':>2} {'model':>9} {'rows':>6} {'features':>8} {'seconds':>8} {'val_auc':>8}")
    for n in args.n:
        X, y = synthetic_data(n, args.rows, config)
        train, val = models.validation_split(len(y), training["validation_fraction"], 0)
        for kind in training["models"]:
            model = models.make_model(kind, n, training, random_state=0)
            start = time.perf_counter()
            models.fit_on_split(model, X, y, train, val)
            seconds = time.perf_counter() - start
            auc = models.classification_metrics(y[val], model.predict_proba(X[val]))["auc"]
            print(f"{n:>2} {kind:>9} {len(train):>6} {X.shape[1]:>8} {seconds:>8.2f} {auc:>8.3f}",
                  flush=True)


if __name__ == "__main__":
    main()
