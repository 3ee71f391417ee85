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

from safeinit.datasets.augmentation import augment as augment_rows
from safeinit.datasets.run_shards import labelled_runs
from safeinit.datasets.scene_shards import read_scenes, scene_rows, within_scene_metrics
from safeinit.core.seeding import STAGE_SCENES, STAGE_TRAINING, integer_seed
from safeinit.core.specs import ANY_N_MAX_FACTOR, SELECTOR_SEED_OFFSET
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
    """The ``set`` feature map of these :class:`~safeinit.features.set_features.SetFeatureParams`
    (``scene_scale`` only when on, so the per-N ``set_net``'s map is what it always was)."""
    fields = {k: v for k, v in params.__dict__.items() if k != "scene_scale"}
    scale = {"scene_scale": True} if params.scene_scale else {}
    return {"map": "set", **{k: float(v) for k, v in fields.items()}, **scale}


def make_set_selector(section: Mapping[str, Any], feature_params, grid, random_state,
                      torch_threads=1, name="set_net"):
    """An unfitted ``set_net`` selector from ``selectors.set_net`` (``set_net_any``: the same
    network, named so, with scale-free ``feature_params``)."""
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
    return FeatureModelSelector(name, model, set_feature_map(feature_params), grid=grid)


def scene_scores(selector, scenes) -> np.ndarray:
    """The selector's scores ``[S, L]`` of every candidate of every scene."""
    fixed = scenes.get("fixed_mask")
    return selector.score(scenes["candidates"], scenes["goals"], fixed)


def within_scene_report(selector, scenes) -> dict:
    """:func:`safeinit.datasets.scene_shards.within_scene_metrics` of the selector on these scenes."""
    return within_scene_metrics(scene_scores(selector, scenes), scenes["success"])


def _scene_blocks(selector, scenes_by_n):
    """``[(X, y, groups), ...]``, one block of feature rows per N of ``{N: scenes}``."""
    blocks = []
    for n in sorted(scenes_by_n):
        states, goals, y, groups = scene_rows(scenes_by_n[n])
        blocks.append((selector.features(states, goals), y, groups))
    return blocks


def set_training_rows(scenes, runs=None, augment=()):
    """The training rows of a set network for one N (``set_net`` of that N, or that N's part of
    ``set_net_any``): ``(states, goals, labels, groups)``.

    Every candidate of the training ``scenes`` (grouped by scene), then the ``runs`` of the
    training shards (``(states[R, N, 3], goals[R, N, 2], labels[R])`` or None): a shard run is one
    labelled candidate drawn from the distribution of the ``region`` candidates, so the pointwise
    loss learns from it as from a scene's candidate; its rows are grouped into pseudo-scenes of
    ``L`` consecutive runs (the scenes' candidate count), which only sizes the batches. Then the
    images of all those rows under the maps ``augment`` generates
    (:func:`safeinit.datasets.augmentation.augment`), each image of a group a group of its own."""
    states, goals, y, groups = scene_rows(scenes)
    if runs is not None:
        r_states, r_goals, r_labels = (np.asarray(a, dtype=t) for a, t in
                                       zip(runs, (float, float, np.int64)))
        per_group = int(np.asarray(scenes["success"]).shape[1])
        start = int(groups.max()) + 1 if len(groups) else 0
        states = np.concatenate([states, r_states])
        goals = np.concatenate([goals, r_goals])
        y = np.concatenate([y, r_labels])
        groups = np.concatenate([groups, start + np.arange(len(r_labels)) // per_group])
    augment = [str(t) for t in (augment or ())]
    if augment:
        rows = len(y)
        states, goals, y = augment_rows(states, goals, y, augment)
        stride = int(groups.max()) + 1
        groups = np.concatenate([groups + k * stride for k in range(len(y) // rows)])
    return states, goals, y, groups


def _dataset_size(train_scenes, val_scenes) -> dict:
    return {"scenes": int(len(train_scenes["scene_index"]) + len(val_scenes["scene_index"])),
            "train_scenes": int(len(train_scenes["scene_index"])),
            "validation_scenes": int(len(val_scenes["scene_index"])),
            "candidates_per_scene": int(train_scenes["success"].shape[1]),
            "candidate_success_rate": float(np.mean(train_scenes["success"]))}


def _check_runs_loss(selector, with_runs: bool) -> None:
    if with_runs and selector.model.loss != "pointwise":
        raise ValueError(f"{selector.name}: training runs are single candidates without a scene "
                         f"to rank in; they need the pointwise loss, not {selector.model.loss!r}")


def fit_any_n_selector(selector, train_by_n: Mapping[int, Mapping], val_by_n: Mapping[int, Mapping],
                       runs_by_n: Mapping[int, Any] | None = None, augment=(),
                       progress=None) -> dict:
    """Fit ``set_net_any`` on the training scenes of every N (``{N: scenes}``; one network,
    :meth:`~safeinit.models.set_network.SetNetworkRanker.fit_blocks`), with the training shards'
    runs of ``runs_by_n`` (``{N: (states, goals, labels)}``, pointwise loss only) and the images
    under ``augment`` (:func:`set_training_rows`); the held-out scenes of every N (as drawn) are
    its validation set. Its report: within-scene metrics per N of the held-out scenes, data sizes
    per N, training time (s)."""
    runs_by_n = dict(runs_by_n or {})
    augment = [str(t) for t in (augment or ())]
    _check_runs_loss(selector, bool(runs_by_n))
    blocks, rows = [], {}
    for n in sorted(train_by_n):
        states, goals, y, groups = set_training_rows(train_by_n[n], runs_by_n.get(n), augment)
        blocks.append((selector.features(states, goals), y, groups))
        rows[n] = len(y)
    validation = _scene_blocks(selector, val_by_n)
    if progress is not None:
        progress(f"features of {sum(rows.values())} training rows of N = {sorted(train_by_n)} "
                 f"computed")
    started = time.perf_counter()
    selector.model.fit_blocks(blocks, validation)
    train_time = time.perf_counter() - started
    per_n = {}
    for n, (X_val, y_val, _) in zip(sorted(val_by_n), validation):
        p_val = selector.model.predict_proba(X_val)[:, 1]
        success = val_by_n[n]["success"]
        n_runs = len(runs_by_n[n][2]) if n in runs_by_n else 0
        per_n[str(n)] = {"validation": classification_metrics(y_val, p_val),
                         "within_scene": within_scene_metrics(p_val.reshape(success.shape),
                                                              success),
                         "dataset": {**_dataset_size(train_by_n[n], val_by_n[n]),
                                     "training_runs": int(n_runs),
                                     "train_rows": int(rows.get(n, 0))}}
    return {"selector": selector.name, "feature_map": selector.feature_map,
            "random_state": int(selector.model.random_state), "model": selector.model.params(),
            "n_vehicles": None, "train_n": [int(n) for n in sorted(train_by_n)],
            "augment": augment, "training_runs_n": [int(n) for n in sorted(runs_by_n)],
            "per_n": per_n, "history": selector.model.history_, "train_time_s": train_time}


def fit_set_selector(selector, train_scenes, val_scenes, runs=None, augment=()) -> dict:
    """Fit a ``set_net`` selector on the training scenes (rows grouped by scene), with the
    held-out scenes as its validation set, and with the training shards' ``runs``
    (``(states, goals, labels)`` or None; pointwise loss only) and the images under ``augment``
    (:func:`set_training_rows`); return its report: pointwise validation metrics of the held-out
    candidates and their ROC curve, within-scene metrics, data sizes and training time (s)."""
    augment = [str(t) for t in (augment or ())]
    _check_runs_loss(selector, runs is not None)
    states, goals, y, groups = set_training_rows(train_scenes, runs, augment)
    v_states, v_goals, v_y, v_groups = scene_rows(val_scenes)
    X, X_val = selector.features(states, goals), selector.features(v_states, v_goals)
    started = time.perf_counter()
    selector.model.fit(X, y, groups, X_val, v_y, v_groups)
    train_time = time.perf_counter() - started
    p_val = selector.model.predict_proba(X_val)[:, 1]
    from safeinit.models.training import roc_points  # lazy: the online path never trains

    # recorded only when used, so the reports of scene-only networks stay what they were
    extra = ({} if runs is None and not augment else
             {"training_runs": 0 if runs is None else int(len(runs[2])), "train_rows": int(len(y))})
    images = {"augment": augment} if augment else {}

    return {"selector": selector.name, "feature_map": selector.feature_map,
            "n_features": int(X.shape[1]), "random_state": int(selector.model.random_state),
            "model": selector.model.params(),
            "validation": classification_metrics(v_y, p_val),
            "within_scene": within_scene_metrics(p_val.reshape(val_scenes["success"].shape),
                                                 val_scenes["success"]),
            "dataset": {**_dataset_size(train_scenes, val_scenes), **extra},
            "history": selector.model.history_, "train_time_s": train_time,
            "validation_roc": roc_points(v_y, p_val), **images}


#: the seed index of ``set_net_any`` (``(seed, training stage, setting, 0, 100 + it)``: N = 0, one
#: network for every N; the registered selectors use 1..9)
ANY_N_SEED_INDEX = 50


def any_n_seed(seed: int, setting: str) -> int:
    """The integer seed of ``set_net_any`` of a setting."""
    return integer_seed(seed, STAGE_TRAINING, setting, 0, SELECTOR_SEED_OFFSET + ANY_N_SEED_INDEX)


#: the ``selectors`` sections that shape ``set_net_any`` (its network and its features)
ANY_N_SECTIONS = ("interaction", "set_net")
#: keys of ``selectors.set_net`` that shape only the per-N ``set_net`` (its training rows;
#: ``set_net_any`` has its own, ``any_n.training_runs`` and ``any_n.augment``)
PER_N_SET_NET_KEYS = ("training_runs", "augment")


def any_n_sections(selectors: Mapping[str, Any]) -> dict:
    """The sections :data:`ANY_N_SECTIONS` of a filled ``selectors`` config without the per-N
    keys :data:`PER_N_SET_NET_KEYS`: what shapes ``set_net_any`` (its rule's params)."""
    sections = {k: dict(selectors[k]) for k in ANY_N_SECTIONS}
    for key in PER_N_SET_NET_KEYS:
        sections["set_net"].pop(key, None)
    return sections


def make_any_n_selector(selectors: Mapping[str, Any], epochs: int, setting: Mapping[str, Any],
                        grid, random_state, torch_threads=1):
    """An unfitted ``set_net_any``: the network of ``selectors.set_net`` (``epochs`` passes) on the
    scale-free set features (``selectors.interaction``'s clip and horizon, the setting's speed);
    ``selectors`` holds the sections :data:`ANY_N_SECTIONS`."""
    from safeinit.features.set_features import SetFeatureParams  # lazy: numba

    interaction, set_net = (selectors[k] for k in ANY_N_SECTIONS)
    features = SetFeatureParams.from_config(interaction, setting["speed"],
                                            setting["danger_radius"], scene_scale=True)
    return make_set_selector({**set_net, "epochs": int(epochs)}, features, grid, random_state,
                             torch_threads=torch_threads, name="set_net_any")


def train_any_n_selector(scene_paths: Mapping[int, Any], selector, validation_fraction: float,
                         seed: int, setting: str, run_paths: Mapping[int, Any] | None = None,
                         augment=(), progress=None) -> dict:
    """Fit ``selector`` (:func:`make_any_n_selector`) on the scene shards ``{N: paths}``: each N's
    scenes split as every per-N selector of that N splits them (:func:`split_scenes`), its
    training scenes pooled, its held-out ones the validation; with every run of the training
    shards ``run_paths`` (``{N: paths}``, an N of ``scene_paths``; no held-out part: the
    held-out scenes are the validation) and the images under ``augment``; the report of
    :func:`fit_any_n_selector` with the setting."""
    train, val, runs = {}, {}, {}
    for n, paths in sorted(scene_paths.items()):
        scenes = read_scenes(paths, int(n))
        train_idx, val_idx = split_scenes(len(scenes["scene_index"]), validation_fraction, seed,
                                          setting, int(n))
        train[int(n)], val[int(n)] = take_scenes(scenes, train_idx), take_scenes(scenes, val_idx)
        if progress is not None:
            progress(f"N={n}: {len(train_idx)} training scenes, {len(val_idx)} held out")
    for n, paths in sorted((run_paths or {}).items()):
        if int(n) not in train:
            raise ValueError(f"set_net_any: training runs of N = {n}, which has no scenes "
                             f"(scene N: {sorted(train)})")
        runs[int(n)] = labelled_runs(paths, int(n))
        if progress is not None:
            progress(f"N={n}: {len(runs[int(n)][2])} training runs")
    report = fit_any_n_selector(selector, train, val, runs, augment, progress=progress)
    report["setting"] = setting
    return report


def any_n_model_description(setting: str, setting_values: Mapping[str, Any], train_n,
                            run_n=(), augment=()) -> str:
    """The registered ``set_net_any``'s description: what it scores, the N it was trained on (the
    N of its training runs and its augmentation, when it had them), the N it scores, and how to
    call it online."""
    ns = sorted(int(k) for k in train_n)
    runs = sorted(int(k) for k in run_n)
    extra = f" and the training runs of N = {', '.join(map(str, runs))}" if runs else ""
    images = f", with their {' and '.join(map(str, augment))} images" if augment else ""
    return (f"safeinit selector set_net_any for setting {setting} (speed "
            f"{setting_values['speed']} m/s, danger radius {setting_values['danger_radius']} m): "
            f"one permutation-invariant set network for any team size, trained on the pooled "
            f"scenes of N = {', '.join(map(str, ns))}{extra}{images}, with scale-free features; "
            f"it scores scenes of 2 <= N <= {ANY_N_MAX_FACTOR * max(ns)} vehicles (predicted "
            "success probability of each candidate start set). Choose starts online with "
            "`safeinit choose --model <this name>`; stored as its safe weights file, no pickle.")
