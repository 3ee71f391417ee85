"""Training time per model kind on a synthetic data set of the paper's size.

``rows`` runs of N vehicles drawn as in data generation (METHOD 5), the 5N (or 6N) feature
vector and a synthetic label (a fixed random smooth rule with about 50 % successes, since no
simulator is involved here), split as the config's ``training.validation_fraction`` holds out;
every model kind of ``kinds`` (default: ``training.models`` of ``config``) is trained with the
config's hyper-parameters. One case per (N, kind): one ``fit`` (unit: training rows; figure:
the validation AUC). The warm-up of the torch networks is a tiny fit that pays torch's one-time
set-up, the warm-up of the others none (a fit holds no compilation). The paper trains each model
in under 30 s.

``set_net`` (the selector's set network, ``selectors.set_net``) trains on synthetic set-feature
rows of the config's scene data size (``selectors.scenes.runs[N]`` scenes x
``evaluation.n_candidates`` candidates, 80 % of the scenes; ``set_net_scenes`` overrides the
scene count), its label a random smooth rule; its AUC is that of the held-out rows.
"""

from __future__ import annotations

import functools

import yaml

from safeinit.features import paper_map as features
from safeinit import models
from safeinit.sim import scenarios

from _common import Case, Workload, repo_path

# after safeinit, which pins the CPU kernels of numpy and torch before they load
import numpy as np

PARAMETERS = {"config": "config.yaml", "sizes": [5], "rows": 10000, "kinds": None,
              "set_net": True, "set_net_scenes": None}
QUICK = {"sizes": [4], "rows": 1000, "kinds": ["logistic", "mlp"], "set_net": False}
#: fits of several seconds each: a few repeats say enough
MAX_REPEAT = 3
TORCH_KINDS = ("mlp",)


def synthetic_data(n: int, rows: int, config: dict, seed: int = 0):
    """Features ``[rows, 5N]`` of training-style draws and a label from a random two-layer rule
    with about 50 % successes."""
    rng = np.random.default_rng(seed)
    params = scenarios.ScenarioParams.from_config(config)
    states, goals = scenarios.training_runs(rng, n, rows, params)
    X = features.feature_vector(states, goals, config["features"]["heading_encoding"])
    z = (X - X.mean(axis=0)) / X.std(axis=0)
    score = np.tanh(z @ rng.normal(size=(X.shape[1], 8))) @ rng.normal(size=8)
    return X, (score > np.median(score)).astype(int)


def synthetic_set_rows(n: int, scenes: int, candidates: int, seed: int = 0):
    """Set-feature rows ``[scenes x candidates, 6N + 13N^2]`` (standard normal), a label from a
    random smooth rule, and the scene of each row."""
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(scenes * candidates, 6 * n + 13 * n * n))
    score = np.tanh(X[:, :40] @ rng.normal(size=(40, 8))) @ rng.normal(size=8)
    y = (score > np.median(score)).astype(int)
    return X, y, np.repeat(np.arange(scenes), candidates)


def torch_set_up() -> None:
    """Torch's one-time set-up (thread pools, first kernels): a tiny fit, not a training cost."""
    models.TorchMLPClassifier(hidden_units=2, epochs=1, random_state=0).fit(
        np.zeros((8, 2)), np.array([0, 1] * 4))


def no_warm_up() -> None:
    """A scikit-learn fit compiles nothing: the first call costs what the others do."""


def held_out_auc(X, y, model) -> dict[str, float]:
    """The fitted model's AUC on the held-out rows, and the feature count."""
    return {"val_auc": models.classification_metrics(y, model.predict_proba(X))["auc"],
            "features": X.shape[1]}


def cases(params: dict) -> list[Case]:
    config = yaml.safe_load(repo_path(params["config"]).read_text())
    training = config["training"]
    kinds = params["kinds"] or training["models"]
    unknown = set(kinds) - set(models.MODEL_KINDS)
    if unknown:
        raise ValueError(f"train: unknown kinds {sorted(unknown)} ({', '.join(models.MODEL_KINDS)})")

    def model_fit(n, kind):
        def prepare():
            X, y = synthetic_data(n, params["rows"], config)
            train, val = models.validation_split(len(y), training["validation_fraction"], 0)

            def fit():
                model = models.make_model(kind, n, training, random_state=0)
                models.fit_on_split(model, X, y, train, val)
                return model
            return Workload(fit, {"rows": len(train)},
                            warm_up=torch_set_up if kind in TORCH_KINDS else no_warm_up,
                            figures=functools.partial(held_out_auc, X[val], y[val]))
        return prepare

    def set_net_fit(n):
        from safeinit.models.set_network import SetNetworkRanker

        section = config["selectors"]["set_net"]

        def prepare():
            scenes = int(params["set_net_scenes"] or config["selectors"]["scenes"]["runs"][str(n)])
            X, y, groups = synthetic_set_rows(n, scenes, int(config["evaluation"]["n_candidates"]))
            train = groups < int(0.8 * scenes)
            keys = ("hidden_units", "edge_units", "edge_layers", "loss", "bce_weight",
                    "learning_rate", "weight_decay", "epochs")  # as scene_training builds it

            def fit():
                model = SetNetworkRanker(**{k: section[k] for k in keys},
                                         batch_groups=int(section["batch_scenes"]), random_state=0)
                return model.fit(X[train], y[train], groups[train])
            return Workload(fit, {"rows": int(train.sum())}, warm_up=torch_set_up,
                            figures=functools.partial(held_out_auc, X[~train], y[~train]))
        return prepare

    found = []
    for n in params["sizes"]:
        for kind in kinds:
            found.append(Case(f"N{n}/{kind}", "rows",
                              {"n_vehicles": n, "kind": kind, "rows": params["rows"],
                               "hyper_parameters": training[kind], "config": params["config"]},
                              model_fit(n, kind), max_repeat=MAX_REPEAT))
        if params["set_net"]:
            section = config["selectors"]["set_net"]
            found.append(Case(f"N{n}/set_net", "rows",
                              {"n_vehicles": n, "kind": "set_net", "hyper_parameters": section,
                               "scenes": params["set_net_scenes"], "config": params["config"]},
                              set_net_fit(n), max_repeat=MAX_REPEAT))
    return found
