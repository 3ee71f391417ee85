"""Training and judging selectors on the scene-grouped data (``safeinit.datasets.scene_shards``).

``docs/method.md`` ("Selectors", "Scene data"). The scenes of one (setting, N) are split once
into training and held-out scenes (:func:`split_scenes`, a generator keyed apart from every
scene's own); ``set_net`` is fitted on the training scenes with its ranking loss
(:func:`fit_set_selector`), and every trained selector, pointwise or not, is judged on the same
held-out scenes (:func:`within_scene_report`): within-scene AUC and top-1 success.
"""

from __future__ import annotations

import time
from typing import Any, Mapping

import numpy as np

from safeinit.datasets.scene_shards import scene_rows, within_scene_metrics
from safeinit.core.seeding import STAGE_SCENES, integer_seed
from safeinit.models.base import classification_metrics, train_val_split
from safeinit.selection.selectors import FeatureModelSelector


def split_scenes(n_scenes: int, validation_fraction: float, seed, setting, n):
    """``(train_idx, val_idx)`` of the scenes (positions in scene order), the split of
    :func:`safeinit.models.train_val_split` with a generator keyed ``(seed, STAGE_SCENES,
    setting, N, 0, 1)`` (a scene's own key is ``(..., N, s)``)."""
    rng = np.random.default_rng(integer_seed(seed, STAGE_SCENES, setting, n, 0, 1))
    return train_val_split(int(n_scenes), float(validation_fraction), rng)


def take_scenes(scenes: Mapping[str, np.ndarray], idx) -> dict:
    """The scenes at positions ``idx``."""
    return {k: np.asarray(v)[idx] for k, v in scenes.items()}


def set_feature_map(params) -> dict:
    """The ``set`` feature map of these :class:`~safeinit.features.set_features.SetFeatureParams`."""
    return {"map": "set", **{k: float(v) for k, v in params.__dict__.items()}}


def make_set_selector(section: Mapping[str, Any], feature_params, grid, random_state,
                      torch_threads=1):
    """An unfitted ``set_net`` selector from ``selectors.set_net``."""
    from safeinit.models.set_network import SetNetworkRanker  # lazy: torch

    model = SetNetworkRanker(hidden_units=int(section["hidden_units"]), loss=str(section["loss"]),
                             bce_weight=float(section["bce_weight"]),
                             learning_rate=float(section["learning_rate"]),
                             weight_decay=float(section["weight_decay"]),
                             epochs=int(section["epochs"]),
                             batch_groups=int(section["batch_scenes"]),
                             torch_threads=int(torch_threads), random_state=int(random_state),
                             edge_units=section["edge_units"],
                             edge_layers=int(section["edge_layers"]))
    return FeatureModelSelector("set_net", model, set_feature_map(feature_params), grid=grid)


def scene_scores(selector, scenes) -> np.ndarray:
    """The selector's scores ``[S, L]`` of every candidate of every scene."""
    fixed = scenes.get("fixed_mask")
    return selector.score(scenes["candidates"], scenes["goals"], fixed)


def within_scene_report(selector, scenes) -> dict:
    """:func:`safeinit.datasets.scene_shards.within_scene_metrics` of the selector on these scenes."""
    return within_scene_metrics(scene_scores(selector, scenes), scenes["success"])


def fit_set_selector(selector, train_scenes, val_scenes) -> dict:
    """Fit a ``set_net`` selector on the training scenes (rows grouped by scene), with the
    held-out scenes as its validation set; return its report: pointwise validation metrics of the
    held-out candidates and their ROC curve, within-scene metrics, data sizes and training time (s)."""
    states, goals, y, groups = scene_rows(train_scenes)
    v_states, v_goals, v_y, v_groups = scene_rows(val_scenes)
    X, X_val = selector.features(states, goals), selector.features(v_states, v_goals)
    started = time.perf_counter()
    selector.model.fit(X, y, groups, X_val, v_y, v_groups)
    train_time = time.perf_counter() - started
    p_val = selector.model.predict_proba(X_val)[:, 1]
    from safeinit.models.training import roc_points  # lazy: the online path never trains

    return {"selector": selector.name, "feature_map": selector.feature_map,
            "n_features": int(X.shape[1]), "random_state": int(selector.model.random_state),
            "model": selector.model.params(),
            "validation": classification_metrics(v_y, p_val),
            "within_scene": within_scene_metrics(p_val.reshape(val_scenes["success"].shape),
                                                 val_scenes["success"]),
            "dataset": {"scenes": int(len(train_scenes["scene_index"]) +
                                      len(val_scenes["scene_index"])),
                        "train_scenes": int(len(train_scenes["scene_index"])),
                        "validation_scenes": int(len(val_scenes["scene_index"])),
                        "candidates_per_scene": int(train_scenes["success"].shape[1]),
                        "candidate_success_rate": float(np.mean(train_scenes["success"]))},
            "history": selector.model.history_, "train_time_s": train_time,
            "validation_roc": roc_points(v_y, p_val)}
