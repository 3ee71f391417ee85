"""Selectors: ways to choose one of a run's candidate start sets, behind one interface.

``docs/method.md`` ("Selectors"). A selector has ``score(candidates, goals, fixed_mask) ->
scores[R, L]`` (higher is better) for ``candidates[R, L, N, 3]``, ``goals[R, N, 2]`` and
``fixed_mask[R, N]``; choosing is the argmax per run, ties to the lowest index
(:func:`choose`). Its fitted state is a model file plus the feature map that feeds it
(:func:`save_selector` / :func:`load_selector`); its online cost is the wall time of scoring
and choosing among all candidates of a cell (:func:`timed_choice`).

Learned selectors (config ``selectors.learned``; each is one module of
:mod:`safeinit.selection.kinds`, listed by :mod:`safeinit.selection.registry`):

- ``paper_mlp``: the paper's network (``training.mlp``) on the paper-literal feature map
  (``selectors.paper_mlp``: twelve o'clock, raw heading), trained here;
- ``mlp``, ``logistic``, ``gbm``: the models of ``training.models`` on the configured feature map
  (the seam-free ``midway`` + ``cos_sin`` by default), the very files the rules ``train_<model>``
  write: nothing is retrained;
- ``interaction_gbm``: histogram gradient boosting (``selectors.interaction_gbm``,
  ``safeinit.models.hist_gradient_boosting_baseline``) on the interaction features of
  :mod:`safeinit.features.interaction`, trained here; scored online by the compiled ensemble of
  :mod:`safeinit.models.tree_scoring` (bit-identical to scikit-learn's ``predict_proba``);
- ``set_net``: the permutation-invariant network of :mod:`safeinit.models.set_network`
  (``selectors.set_net``) on per-vehicle and per-pair features, trained here with a ranking loss
  on the scene-grouped data of :mod:`safeinit.datasets.scene_shards` (``selectors.scenes``).

Reference selectors that need the outcomes (``rollout``, ``hybrid_k``) are not scorers: they
are choices computed from the stored outcomes in :mod:`safeinit.evaluation.selector_tables`.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from safeinit.core.io import read_json, write_json_atomic
from safeinit.datasets.augmentation import augment as augment_rows
from safeinit.features.interaction import (InteractionParams, interaction_feature_names,
                                           interaction_features)
from safeinit.features.paper_map import feature_names, feature_vector
from safeinit.models.base import (classification_metrics, fit_on_split, loss_history,
                                  validation_split)
from safeinit.models.kinds import load_model, save_model
from safeinit.models.tree_scoring import CompiledClassifier, compile_ensemble, predict_p1
from safeinit.selection.choice import choose_learned

# numba, torch, scikit-learn and scipy are imported where used, so that the rule files can read
# this module's names without paying for them

#: the feature maps computed on the setting's value grid (a selector on one needs the grid)
FEATURE_MAPS_ON_GRID = ("interaction", "set")


def choose(scores) -> np.ndarray:
    """Index of the highest score per run ``[R]``, ties to the lowest index."""
    return choose_learned(scores)


class FeatureModelSelector:
    """A classifier of success on a feature map: the score is the predicted probability.

    ``feature_map`` is ``{"map": "ccw", "reference": ..., "heading_encoding": ...}`` (the paper's
    ordered states and goals, :func:`safeinit.features.feature_vector`), ``{"map":
    "interaction", **InteractionParams fields}`` (:func:`safeinit.features.interaction.interaction_features`,
    which needs ``grid``) or ``{"map": "set", **SetFeatureParams fields}``
    (:func:`safeinit.features.set_features.set_feature_matrix`, which needs ``grid``).
    """

    def __init__(self, name: str, model, feature_map: Mapping[str, Any], grid=None):
        self.name = name
        self.model = model
        self.feature_map = dict(feature_map)
        if self.feature_map.get("map") not in ("ccw", "interaction", "set"):
            raise ValueError(f"selector {name}: feature map must be 'ccw', 'interaction' or "
                             f"'set', got {self.feature_map.get('map')!r}")
        if self.feature_map["map"] == "set":
            from safeinit.features.set_features import SetFeatureParams  # lazy: numba

            if grid is None:
                raise ValueError(f"selector {name}: set features need the value grid")
            self._set = SetFeatureParams(**{k: v for k, v in self.feature_map.items()
                                            if k != "map"})
        if self.feature_map["map"] == "interaction":
            if grid is None:
                raise ValueError(f"selector {name}: interaction features need the value grid")
            fields = {k: v for k, v in self.feature_map.items() if k != "map"}
            self._interaction = InteractionParams(**fields)
        self.grid = grid
        self.threads = 1     # threads of the set network's online scorer (the same bits for any)
        self.history = None  # per-epoch loss records of fit_selector (models.loss_history)
        self.compile()

    def compile(self) -> None:
        """Compile a fitted histogram-boosting model for online scoring (:mod:`safeinit.models.tree_scoring`);
        called on construction and after fitting."""
        self._compiled = None
        if isinstance(self.model, CompiledClassifier):  # read as its arrays (online call)
            self._compiled = self.model.ensemble
        elif type(self.model).__name__ == "HistGradientBoostingClassifier" and \
                hasattr(self.model, "_predictors"):  # fitted

            self._compiled = compile_ensemble(self.model)

    def predict_p1(self, X) -> np.ndarray:
        """Predicted success probability of feature rows ``X[n, d]`` (a histogram-boosting
        model through its compiled ensemble, the same bits as its ``predict_proba``)."""
        if self._compiled is not None:
            return predict_p1(self._compiled, X)
        return self.model.predict_proba(X)[:, 1]

    def features(self, states, goals) -> np.ndarray:
        """Feature matrix of scenes ``states[..., N, 3]``, ``goals[..., N, 2]``."""
        if self.feature_map["map"] == "ccw":
            return feature_vector(states, goals, self.feature_map["heading_encoding"],
                                  self.feature_map["reference"])
        if self.feature_map["map"] == "set":
            from safeinit.features.set_features import set_feature_matrix  # lazy: numba

            return set_feature_matrix(states, goals, self.grid, self._set)
        return interaction_features(states, goals, self.grid, self._interaction)

    def score(self, candidates, goals, fixed_mask=None) -> np.ndarray:
        """Predicted success probability ``[R, L]`` of every candidate (``fixed_mask`` unused:
        a fixed vehicle has the same start in every candidate)."""
        candidates = np.asarray(candidates, dtype=float)
        runs, n_cand, n = candidates.shape[:3]
        rep_goals = np.broadcast_to(np.asarray(goals, dtype=float)[:, None],
                                    (runs, n_cand, n, 2))
        states, goals = candidates.reshape(-1, n, 3), rep_goals.reshape(-1, n, 2)
        if self.feature_map["map"] == "set":  # features and network in one numba pass
            from safeinit.models.set_scoring import success_probability  # lazy: numba

            return success_probability(self.model, states, goals, self.grid, self._set,
                                       threads=self.threads).reshape(runs, n_cand)
        return self.predict_p1(self.features(states, goals)).reshape(runs, n_cand)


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


def fit_selector(selector: FeatureModelSelector, states, goals, labels, validation_fraction,
                 random_state, augment=()) -> dict:
    """Fit on training runs ``states[M, N, 3]``, ``goals[M, N, 2]``, ``labels[M]`` with a held-out
    split (:func:`safeinit.models.validation_split`, fitted by
    :func:`safeinit.models.fit_on_split`); return a report with the validation metrics, data size
    and training time (s) and the validation ROC curve (:func:`safeinit.models.training.roc_points`).
    The per-epoch loss history goes to ``selector.history`` (the model
    file keeps it). ``augment`` (transforms of :mod:`safeinit.datasets.augmentation`,
    ``selectors.<name>.augment``) adds the images of the training part under the group they
    generate; the validation part stays as drawn."""
    y = np.asarray(labels, dtype=np.int64)
    train_idx, val_idx = validation_split(len(y), validation_fraction, random_state)
    augment = [str(t) for t in (augment or ())]
    if augment:
        states, goals = np.asarray(states, dtype=float), np.asarray(goals, dtype=float)
        s_train, g_train, y_train = augment_rows(states[train_idx], goals[train_idx],
                                                 y[train_idx], augment)
        X_train = selector.features(s_train, g_train)
        X_val = selector.features(states[val_idx], goals[val_idx])
        model = selector.model
        if getattr(model, "splits_in_fit", False) is True:
            # the held-out rows are not among the augmented ones: no split inside fit (the
            # network's weights do not depend on its validation rows, only its history does)
            model.set_params(validation_fraction=0.0)
        started = time.perf_counter()
        model.fit(X_train, y_train)
        selector.history = loss_history(model, X_train, y_train, X_val, y[val_idx])
    else:
        X = selector.features(states, goals)
        X_train, y_train, X_val = X[train_idx], y[train_idx], X[val_idx]
        started = time.perf_counter()
        selector.history = fit_on_split(selector.model, X, y, train_idx, val_idx)
    train_time = time.perf_counter() - started
    selector.compile()
    p_val = selector.predict_p1(X_val)
    from safeinit.models.training import roc_points  # lazy: the online path never trains

    return {"selector": selector.name, "feature_map": selector.feature_map,
            "n_features": int(X_train.shape[1]), "random_state": int(random_state),
            "augment": augment, "augmented_train_size": int(len(y_train)),
            "validation": classification_metrics(y[val_idx], p_val),
            "dataset": {"size": int(len(y)), "success_rate": float(y.mean()),
                        "train_size": int(len(train_idx)), "validation_size": int(len(val_idx))},
            "train_time_s": train_time, "validation_roc": roc_points(y[val_idx], p_val)}


def save_selector(selector: FeatureModelSelector, model_path, report: Mapping[str, Any],
                  report_path) -> None:
    """Write the model file (``safeinit.models.save_model``, with ``selector.history``;
    a set network: ``safeinit.models.set_network.save_set_network``) and the report with the feature map
    (JSON), each atomically."""
    if selector.feature_map.get("map") == "set":
        from safeinit.models.set_network import save_set_network  # lazy: torch

        save_set_network(selector.model, model_path)
    else:
        save_model(selector.model, model_path, history=selector.history)
    write_json_atomic(report_path, {**report, "feature_map": selector.feature_map})


def load_selector(name, model_path, feature_map=None, report_path=None, grid=None):
    """A fitted :class:`FeatureModelSelector` from its model file and its feature map (given, or
    read from the report JSON written by :func:`save_selector`)."""
    if feature_map is None:
        if report_path is None:
            raise ValueError(f"selector {name}: give a feature map or the report file")
        feature_map = read_json(report_path)["feature_map"]
    if feature_map.get("map") == "set":
        from safeinit.models.set_network import load_set_network  # lazy: torch

        return FeatureModelSelector(name, load_set_network(Path(model_path)), feature_map,
                                    grid=grid)

    return FeatureModelSelector(name, load_model(Path(model_path)), feature_map, grid=grid)


# --------------------------------------------------------------------------------------------
# registry: feature names and descriptions of a trained selector's registered model
# --------------------------------------------------------------------------------------------
def selector_feature_names(feature_map: Mapping[str, Any], n: int) -> list[str]:
    """Column names of a selector's model input: :func:`safeinit.features.feature_names` of a
    ``ccw`` map, :func:`safeinit.features.interaction.interaction_feature_names` of an ``interaction``
    map (the registered model's signature)."""
    if feature_map.get("map") == "ccw":
        return feature_names(n, feature_map["heading_encoding"])
    if feature_map.get("map") == "interaction":
        return interaction_feature_names(n)
    if feature_map.get("map") == "set":
        from safeinit.features.set_features import set_feature_names  # lazy: numba

        return set_feature_names(n)
    raise ValueError(f"unknown feature map {feature_map.get('map')!r}")


def _training_size(dataset: Mapping[str, Any]) -> str:
    """"<train> of <all> simulated runs" (or scenes, for a selector trained on the scene data)."""
    if "scenes" in dataset:
        return (f"{dataset.get('train_scenes', '?')} of {dataset['scenes']} simulated scenes of "
                f"{dataset.get('candidates_per_scene', '?')} candidates")
    return f"{dataset.get('train_size', '?')} of {dataset.get('size', '?')} simulated runs"


def selector_model_description(name: str, feature_map: Mapping[str, Any], setting: str,
                               setting_values: Mapping[str, Any], n: int, n_features: int,
                               dataset: Mapping[str, Any]) -> str:
    """The registered selector model's description: what it scores, its features, data size, and
    how to call it online (``safeinit.cli.choose``)."""
    if feature_map.get("map") == "ccw":
        inputs = (f"the paper's feature map (reference {feature_map['reference']}, heading "
                  f"encoding {feature_map['heading_encoding']}, vehicles in counter-clockwise order)")
    elif feature_map.get("map") == "set":
        inputs = ("the set features of safeinit.models.set_network (per vehicle and per ordered pair; "
                  "a permutation-invariant network over vehicles, trained on scene-grouped data)")
    else:
        inputs = ("the interaction features of safeinit.features.interaction (pair values, closest "
                  "approaches, predicted meetings; invariant to relabelling and rotation)")
    return (f"safeinit selector {name} for setting {setting} (speed {setting_values['speed']} m/s, "
            f"danger radius {setting_values['danger_radius']} m), N = {n} vehicles: predicted "
            f"success probability of a candidate start set from {n_features} features, {inputs}. "
            f"Trained on {_training_size(dataset)}. Choose starts online with `python -m safeinit.cli.choose --model <this name>` "
            "(safeinit.selection.online_api.choose_starts); stored as its safe weights file, no pickle.")
