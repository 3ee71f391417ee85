"""Training time per model kind on a synthetic data set of the paper's size.

10000 runs of N vehicles drawn as in data generation (METHOD 5), the 5N (or 6N) feature vector,
and a synthetic label (a fixed random smooth rule, since no simulator is involved here), split
80 / 20; every model kind of ``config.yaml`` is trained with the config's hyper-parameters.
Prints seconds per model (``fit`` only, after a warm-up that pays torch's one-time setup) and
the validation AUC. The paper trains each model in under 30 s. ``set_net`` (the selector's set
network, ``selectors.set_net``) trains on synthetic set-feature rows of the config's scene data
size (``selectors.scenes.runs[N]`` scenes x ``evaluation.n_candidates`` candidates, 80 % of the
scenes), its label a random smooth rule; its AUC is that of the held-out rows.

    python benchmarks/train.py [--n 4 5 6] [--rows 10000] [--config config.yaml] [--no-set-net]
        [--kinds mlp logistic gbm]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from safeinit import models
from safeinit.features import paper_map as features
from safeinit.sim import scenarios  # noqa: E402
from _machine import machine_line  # noqa: E402  (benchmarks/_machine.py)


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


def synthetic_set_rows(n: int, scenes: int, candidates: int, seed: int = 0):
    """Set-feature rows ``[scenes x candidates, 6N + 13N^2]`` (standard normal), a label from a
    random smooth rule, and the scene of each row."""
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(scenes * candidates, 6 * n + 13 * n * n))
    score = np.tanh(X[:, :40] @ rng.normal(size=(40, 8))) @ rng.normal(size=8)
    y = (score > np.median(score)).astype(int)
    return X, y, np.repeat(np.arange(scenes), candidates)


def time_set_net(n: int, config: dict) -> None:
    from safeinit.models.set_network import SetNetworkRanker

    section = config["selectors"]["set_net"]
    scenes = int(config["selectors"]["scenes"]["runs"][str(n)])
    X, y, groups = synthetic_set_rows(n, scenes, int(config["evaluation"]["n_candidates"]))
    train = groups < int(0.8 * scenes)
    keys = ("hidden_units", "edge_units", "edge_layers", "loss", "bce_weight", "learning_rate",
            "weight_decay", "epochs")  # the estimator's parameters, as scene_training builds it
    model = SetNetworkRanker(**{k: section[k] for k in keys},
                             batch_groups=int(section["batch_scenes"]), random_state=0)
    start = time.perf_counter()
    model.fit(X[train], y[train], groups[train])
    seconds = time.perf_counter() - start
    auc = models.classification_metrics(y[~train], model.predict_proba(X[~train]))["auc"]
    print(f"{n:>2} {'set_net':>9} {int(train.sum()):>6} {X.shape[1]:>8} {seconds:>8.2f} "
          f"{auc:>8.3f}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(Path(__file__).resolve().parents[1] / "config.yaml"))
    parser.add_argument("--n", type=int, nargs="+", default=[5])
    parser.add_argument("--rows", type=int, default=10000)
    parser.add_argument("--no-set-net", action="store_true", help="skip the set network")
    parser.add_argument("--kinds", nargs="+", default=None,
                        help="model kinds of training.models to time (default: all)")
    args = parser.parse_args()
    config = yaml.safe_load(Path(args.config).read_text())
    training = config["training"]
    print(machine_line())
    warm_up = models.TorchMLPClassifier(hidden_units=2, epochs=1, random_state=0)
    start = time.perf_counter()
    warm_up.fit(np.zeros((8, 2)), np.array([0, 1] * 4))
    print(f"torch first-call setup (excluded below): {time.perf_counter() - start:.2f} s")
    print(f"{'N':>2} {'model':>9} {'rows':>6} {'features':>8} {'seconds':>8} {'val_auc':>8}")
    for n in args.n:
        X, y = synthetic_data(n, args.rows, config)
        train, val = models.validation_split(len(y), training["validation_fraction"], 0)
        for kind in args.kinds or training["models"]:
            model = models.make_model(kind, n, training, random_state=0)
            start = time.perf_counter()
            models.fit_on_split(model, X, y, train, val)
            seconds = time.perf_counter() - start
            auc = models.classification_metrics(y[val], model.predict_proba(X[val]))["auc"]
            print(f"{n:>2} {kind:>9} {len(train):>6} {X.shape[1]:>8} {seconds:>8.2f} {auc:>8.3f}",
                  flush=True)
        if not args.no_set_net:
            time_set_net(n, config)


if __name__ == "__main__":
    main()
