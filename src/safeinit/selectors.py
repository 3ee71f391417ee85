"""Selectors: ways to choose one of a run's candidate start sets, behind one interface.

``docs/method.md`` ("Selectors"). A selector has ``score(candidates, goals, fixed_mask) ->
scores[R, L]`` (higher is better) for ``candidates[R, L, N, 3]``, ``goals[R, N, 2]`` and
``fixed_mask[R, N]``; choosing is the argmax per run, ties to the lowest index
(:func:`choose`). Its fitted state is a model file plus the feature map that feeds it
(:func:`save_selector` / :func:`load_selector`); its online cost is the wall time of scoring
and choosing among all candidates of a cell (:func:`timed_choice`).

Learned selectors (config ``selectors.learned``):

- ``paper_mlp``: the paper's network (``training.mlp``) on the paper-literal feature map
  (``selectors.paper_mlp``: twelve o'clock, raw heading), trained here;
- ``mlp``, ``logistic``, ``gbm``: the models of ``training.models`` on the configured feature map
  (the seam-free ``midway`` + ``cos_sin`` by default), the very files the rules ``train_<model>``
  write: nothing is retrained;
- ``interaction_gbm``: histogram gradient boosting (``selectors.interaction_gbm``,
  ``safeinit.models.HistGradientBoostingBaseline``) on the interaction features of
  :mod:`safeinit.interaction`, trained here; scored online by the compiled ensemble of
  :mod:`safeinit.tree_scoring` (bit-identical to scikit-learn's ``predict_proba``).

Reference selectors that need the outcomes (``rollout``, ``hybrid_k``) are not scorers: they
are choices computed from the stored outcomes in :mod:`safeinit.selector_tables`.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .io import read_json, write_json_atomic

# numba, torch, scikit-learn and scipy are imported where used, so that the rule files can read
# this module's names without paying for them

LEARNED_SELECTORS = ("paper_mlp", "mlp", "logistic", "gbm", "interaction_gbm")
#: selectors that are the files of the rules train_<model> (training.models)
MODEL_SELECTORS = ("mlp", "logistic", "gbm")
#: selectors trained by the rule train_selector
TRAINED_SELECTORS = ("paper_mlp", "interaction_gbm")
SELECTOR_SUFFIX = {"paper_mlp": ".pt", "interaction_gbm": ".skops"}

DEFAULTS = {
    "learned": list(LEARNED_SELECTORS),
    "paper_mlp": {"reference": "twelve_oclock", "heading_encoding": "raw"},
    "interaction": {"meet_radius_factor": 1.5, "meet_window": 6.0, "heading_horizon": 3.0,
                    "value_clip": 30.0},
    "interaction_gbm": {"max_iter": 200, "learning_rate": 0.05, "max_leaf_nodes": 15,
                        "l2_regularization": 0.0},
    "hybrid_base": "interaction_gbm",
    "hybrid_k": [2, 3],
    "timing_runs": 5,
}


def selector_config(config: Mapping[str, Any]) -> dict:
    """The ``selectors`` section of a validated config with every default filled in."""
    section = dict(config.get("selectors", {}) or {})
    out = {}
    for key, default in DEFAULTS.items():
        value = section.get(key, default)
        out[key] = {**default, **value} if isinstance(default, dict) else value
    return out


def choose(scores) -> np.ndarray:
    """Index of the highest score per run ``[R]``, ties to the lowest index."""
    from .evaluation import choose_learned

    return choose_learned(scores)


class FeatureModelSelector:
    """A classifier of success on a feature map: the score is the predicted probability.

    ``feature_map`` is ``{"map": "ccw", "reference": ..., "heading_encoding": ...}`` (the paper's
    ordered states and goals, :func:`safeinit.features.feature_vector`) or ``{"map":
    "interaction", **InteractionParams fields}`` (:func:`safeinit.interaction.interaction_features`,
    which needs ``grid``).
    """

    def __init__(self, name: str, model, feature_map: Mapping[str, Any], grid=None):
        self.name = name
        self.model = model
        self.feature_map = dict(feature_map)
        if self.feature_map.get("map") not in ("ccw", "interaction"):
            raise ValueError(f"selector {name}: feature map must be 'ccw' or 'interaction', got "
                             f"{self.feature_map.get('map')!r}")
        if self.feature_map["map"] == "interaction":
            from .interaction import InteractionParams

            if grid is None:
                raise ValueError(f"selector {name}: interaction features need the value grid")
            fields = {k: v for k, v in self.feature_map.items() if k != "map"}
            self._interaction = InteractionParams(**fields)
        self.grid = grid
        self.compile()

    def compile(self) -> None:
        """Compile a fitted histogram-boosting model for online scoring (:mod:`safeinit.tree_scoring`);
        called on construction and after fitting."""
        self._compiled = None
        if getattr(self.model, "kind", None) == "hgb" and \
                getattr(self.model, "estimator_", None) is not None:
            from .tree_scoring import compile_ensemble

            self._compiled = compile_ensemble(self.model.estimator_)

    def predict_p1(self, X) -> np.ndarray:
        """Predicted success probability of feature rows ``X[n, d]`` (a histogram-boosting
        model through its compiled ensemble, the same bits as its ``predict_proba``)."""
        if self._compiled is not None:
            from .tree_scoring import predict_p1

            return predict_p1(self._compiled, X)
        return self.model.predict_proba(X)[:, 1]

    def features(self, states, goals) -> np.ndarray:
        """Feature matrix of scenes ``states[..., N, 3]``, ``goals[..., N, 2]``."""
        from .features import feature_vector
        from .interaction import interaction_features

        if self.feature_map["map"] == "ccw":
            return feature_vector(states, goals, self.feature_map["heading_encoding"],
                                  self.feature_map["reference"])
        return interaction_features(states, goals, self.grid, self._interaction)

    def score(self, candidates, goals, fixed_mask=None) -> np.ndarray:
        """Predicted success probability ``[R, L]`` of every candidate (``fixed_mask`` unused:
        a fixed vehicle has the same start in every candidate)."""
        candidates = np.asarray(candidates, dtype=float)
        runs, n_cand, n = candidates.shape[:3]
        rep_goals = np.broadcast_to(np.asarray(goals, dtype=float)[:, None],
                                    (runs, n_cand, n, 2))
        X = self.features(candidates.reshape(-1, n, 3), rep_goals.reshape(-1, n, 2))
        return self.predict_p1(X).reshape(runs, n_cand)


class ConstantSelector:
    """Scores every candidate by ``scores[l]`` of its index: chooses like a fixed index when one
    score is the largest (the interface's simplest case)."""

    def __init__(self, scores):
        self.name = "constant"
        self.scores = np.asarray(scores, dtype=float)

    def score(self, candidates, goals, fixed_mask=None) -> np.ndarray:
        runs, n_cand = np.asarray(candidates).shape[:2]
        if self.scores.shape != (n_cand,):
            raise ValueError(f"constant scores have shape {self.scores.shape}, need ({n_cand},)")
        return np.broadcast_to(self.scores, (runs, n_cand)).copy()


class OutcomeSelector:
    """Handed the outcomes: scores a success above every failure, fewer violations higher.
    Chooses like :func:`safeinit.evaluation.oracle_choice`; the ``rollout`` reference is this
    selector with the outcomes simulated online."""

    def __init__(self, success, violations):
        self.name = "outcome"
        self.success = np.asarray(success, dtype=bool)
        self.violations = np.asarray(violations, dtype=float)

    def score(self, candidates, goals, fixed_mask=None) -> np.ndarray:
        if np.asarray(candidates).shape[:2] != self.success.shape:
            raise ValueError("outcomes and candidates disagree in shape [R, L]")
        # any success beats any failure; among equals, fewer violations is better
        return np.where(self.success, 1.0e9, 0.0) - self.violations


def timed_choice(selector, candidates, goals, fixed_mask):
    """``(choice[R], scores[R, L], seconds)``: the wall time of scoring and choosing among all
    candidates of a cell (s), after one untimed call on the first run (one-off set-up costs such
    as torch's first forward or numba compilation are not online costs)."""
    selector.score(candidates[:1], goals[:1], fixed_mask[:1])
    started = time.perf_counter()
    scores = selector.score(candidates, goals, fixed_mask)
    choice = choose(scores)
    return choice, scores, time.perf_counter() - started


# --------------------------------------------------------------------------------------------
# training and files
# --------------------------------------------------------------------------------------------
def paper_feature_map(section: Mapping[str, Any]) -> dict:
    """The ``ccw`` feature map of ``selectors.paper_mlp``."""
    return {"map": "ccw", "reference": section["reference"],
            "heading_encoding": section["heading_encoding"]}


def interaction_feature_map(params) -> dict:
    """The ``interaction`` feature map of these parameters (plain values, JSON-ready)."""
    return {"map": "interaction", **{k: float(v) for k, v in params.__dict__.items()}}


def make_trained_selector(name, n, training_config, selectors_config, random_state,
                          interaction_params=None, grid=None) -> FeatureModelSelector:
    """An unfitted selector of :data:`TRAINED_SELECTORS`: ``paper_mlp`` takes its network from
    ``training.mlp`` (width per N), ``interaction_gbm`` its histogram-boosting trees from
    ``selectors.interaction_gbm``."""
    from .models import HistGradientBoostingBaseline, MLPClassifier

    if name == "paper_mlp":
        mlp = training_config["mlp"]
        hidden = mlp["hidden_units"]
        if str(n) not in hidden:
            raise KeyError(f"training.mlp.hidden_units has no entry for N = {n}")
        model = MLPClassifier(hidden_units=int(hidden[str(n)]),
                              learning_rate=float(mlp["learning_rate"]), epochs=int(mlp["epochs"]),
                              batch_size=int(mlp["batch_size"]),
                              torch_threads=int(mlp["torch_threads"]), random_state=random_state)
        return FeatureModelSelector(name, model, paper_feature_map(selectors_config["paper_mlp"]))
    if name == "interaction_gbm":
        gbm = selectors_config["interaction_gbm"]
        model = HistGradientBoostingBaseline(max_iter=int(gbm["max_iter"]),
                                             learning_rate=float(gbm["learning_rate"]),
                                             max_leaf_nodes=int(gbm["max_leaf_nodes"]),
                                             l2_regularization=float(gbm["l2_regularization"]),
                                             random_state=random_state)
        return FeatureModelSelector(name, model, interaction_feature_map(interaction_params),
                                    grid=grid)
    raise ValueError(f"selector {name!r} is not trained here; trained selectors are "
                     f"{TRAINED_SELECTORS}")


def fit_selector(selector: FeatureModelSelector, states, goals, labels, validation_fraction,
                 random_state) -> dict:
    """Fit on training runs ``states[M, N, 3]``, ``goals[M, N, 2]``, ``labels[M]`` with a held-out
    split (the split of :func:`safeinit.models.train_val_split`); return a report with the
    validation metrics, data size and training time (s)."""
    from .models import classification_metrics, train_val_split

    X = selector.features(states, goals)
    y = np.asarray(labels, dtype=np.int64)
    rng = np.random.default_rng(random_state)
    train_idx, val_idx = train_val_split(len(y), validation_fraction, rng)
    started = time.perf_counter()
    selector.model.fit(X[train_idx], y[train_idx], X[val_idx], y[val_idx])
    train_time = time.perf_counter() - started
    selector.compile()
    p_val = selector.predict_p1(X[val_idx])
    return {"selector": selector.name, "feature_map": selector.feature_map,
            "n_features": int(X.shape[1]), "random_state": int(random_state),
            "validation": classification_metrics(y[val_idx], p_val),
            "dataset": {"size": int(len(y)), "success_rate": float(y.mean()),
                        "train_size": int(len(train_idx)), "validation_size": int(len(val_idx))},
            "train_time_s": train_time}


def save_selector(selector: FeatureModelSelector, model_path, report: Mapping[str, Any],
                  report_path) -> None:
    """Write the model file (``safeinit.models.save_model``) and the report with the feature map
    (JSON), each atomically."""
    from .models import save_model

    save_model(selector.model, model_path)
    write_json_atomic(report_path, {**report, "feature_map": selector.feature_map})


def load_selector(name, model_path, feature_map=None, report_path=None, grid=None):
    """A fitted :class:`FeatureModelSelector` from its model file and its feature map (given, or
    read from the report JSON written by :func:`save_selector`)."""
    if feature_map is None:
        if report_path is None:
            raise ValueError(f"selector {name}: give a feature map or the report file")
        feature_map = read_json(report_path)["feature_map"]
    from .models import load_model

    return FeatureModelSelector(name, load_model(Path(model_path)), feature_map, grid=grid)


# --------------------------------------------------------------------------------------------
# registry: feature names and descriptions of a trained selector's registered model
# --------------------------------------------------------------------------------------------
def selector_feature_names(feature_map: Mapping[str, Any], n: int) -> list[str]:
    """Column names of a selector's model input: :func:`safeinit.features.feature_names` of a
    ``ccw`` map, :func:`safeinit.interaction.interaction_feature_names` of an ``interaction``
    map (the registered model's signature)."""
    if feature_map.get("map") == "ccw":
        from .features import feature_names

        return feature_names(n, feature_map["heading_encoding"])
    if feature_map.get("map") == "interaction":
        from .interaction import interaction_feature_names

        return interaction_feature_names(n)
    raise ValueError(f"unknown feature map {feature_map.get('map')!r}")


def selector_model_description(name: str, feature_map: Mapping[str, Any], setting: str,
                               setting_values: Mapping[str, Any], n: int, n_features: int,
                               dataset: Mapping[str, Any]) -> str:
    """The registered selector model's description: what it scores, its features, data size, and
    how to call it online (``safeinit.choose``)."""
    if feature_map.get("map") == "ccw":
        inputs = (f"the paper's feature map (reference {feature_map['reference']}, heading "
                  f"encoding {feature_map['heading_encoding']}, vehicles in counter-clockwise order)")
    else:
        inputs = ("the interaction features of safeinit.interaction (pair values, closest "
                  "approaches, predicted meetings; invariant to relabelling and rotation)")
    return (f"safeinit selector {name} for setting {setting} (speed {setting_values['speed']} m/s, "
            f"danger radius {setting_values['danger_radius']} m), N = {n} vehicles: predicted "
            f"success probability of a candidate start set from {n_features} features, {inputs}. "
            f"Trained on {dataset.get('train_size', '?')} of {dataset.get('size', '?')} simulated "
            f"runs. Choose starts online with `python -m safeinit.choose --model <this name>` "
            "(safeinit.online_api.choose_starts); stored as its safe weights file, no pickle.")
