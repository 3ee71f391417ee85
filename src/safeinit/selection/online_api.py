"""The online phase as a call: a new scene in, the chosen start set out, in milliseconds.

``docs/method.md`` ("Selectors"); the command is :mod:`safeinit.cli.choose`. A scene is the proposed
starts ``starts[N, 3]`` (``qx, qy, th``; m, rad), the goals ``goals[N, 2]`` (m) and which
vehicles are fixed (``fixed[N]``, bool: a fixed vehicle keeps its proposed start). Like the
evaluation protocol, :func:`choose_starts` draws ``L`` candidate start sets, every movable
vehicle uniformly in the box ``+-box_xy`` (m), ``+-box_heading`` (rad) about its proposed start
(the ``jittered`` / ``box_jitter`` reading: a new scene has no slots) with the generator of
``numpy.random.SeedSequence(seed)``, scores them with a selector and returns the best one (ties to
the lowest index) with every candidate's score.

A selector comes from the MLflow registry by name and alias or version
(:func:`load_registered_selector`: the model file through
:func:`safeinit.tracking.load_registered_model`, no pickle; its feature map from the training
run's report artifact ``metrics/<name>.json``) or from a model file and its report
(:func:`load_file_selector`). Selectors on the interaction or set features need the setting's
value grid. Every kind loads the same way: the model file by
:func:`safeinit.models.kinds.load_scoring_model` (a histogram-boosting ensemble as its compiled
arrays, without scikit-learn), the features by the report's feature map, so a new kind needs
nothing here.

**What the call refuses** (:class:`SceneError`, the command's exit status 2 with one line): a
scene the selector cannot judge. Headings are wrapped to ``[-pi, pi)`` before anything else (a
heading of ``th + 14 pi`` is the heading ``th``). Starts and goals must be finite and lie inside
the *training arena*: the disk about the origin of radius ``R_N + 2 box_xy``, where ``R_N =
base_radius + radius_per_vehicle (N - 3)`` is the nominal circle of the training scenarios and
``box_xy`` the half-width of their regions (every training start lies within ``R_N + sqrt(2)
box_xy``, every goal on the circle); no two vehicles may start closer than the danger radius
(they would be in conflict before the first step). The scenario geometry is the report's
``scenario`` entry where it has one, else the defaults of
:class:`safeinit.sim.scenarios.ScenarioParams` (the geometry of every shipped config); the danger
radius is the feature map's, the registered run's parameter or the value grid's.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from safeinit import tracking
from safeinit.core.io import read_json
from safeinit.core.specs import check_team_size
from safeinit.features.paper_map import DEFAULT_REFERENCE
from safeinit.models.kinds import load_scoring_model
from safeinit.selection.selectors import FEATURE_MAPS_ON_GRID, FeatureModelSelector
from safeinit.sim.scenarios import ScenarioParams, draw_in_box, wrap_angle

DEFAULT_CANDIDATES = 10


class SceneError(ValueError):
    """The scene does not fit the call: wrong shapes, NaN, or another N than the selector's."""


class SelectorNotFound(LookupError):
    """No registered model of that name, alias or version (the message says which)."""


@dataclass(frozen=True)
class TrainingArena:
    """Where the training scenes of ``N`` vehicles lie: starts and goals within ``radius`` (m) of
    the origin, no two starts closer than ``danger_radius`` (m; None: not checked)."""

    radius: float
    danger_radius: float | None = None

    @classmethod
    def of(cls, n: int, scenario=None, danger_radius=None) -> "TrainingArena":
        """The arena of ``n`` vehicles under the scenario geometry ``scenario`` (a mapping of
        :class:`ScenarioParams` fields; None: its defaults): radius ``R_N + 2 box_xy``."""
        known = {f.name for f in fields(ScenarioParams)}
        params = ScenarioParams(**{k: v for k, v in dict(scenario or {}).items() if k in known})
        nominal = params.base_radius + params.radius_per_vehicle * (int(n) - 3)
        return cls(radius=float(nominal + 2.0 * params.box_xy),
                   danger_radius=None if danger_radius is None else float(danger_radius))


@dataclass
class LoadedSelector:
    """A fitted selector with where it came from: ``source`` (``models:/name/version`` or a file
    path), ``n_vehicles`` (None if unknown), the time it took to load (ms) and the
    :class:`TrainingArena` of the scenes it can judge (None: unchecked)."""

    selector: Any
    source: str
    n_vehicles: int | None
    load_ms: float
    name: str | None = None
    version: int | None = None
    arena: TrainingArena | None = None
    #: an any-N selector (``set_net_any``): the N it was trained on, and what its arena of a
    #: scene's N is made of (the report's scenario geometry, the danger radius in m)
    train_n: list[int] | None = None
    scenario: dict | None = None
    danger_radius: float | None = None


@dataclass
class Choice:
    """What :func:`choose_starts` returns. ``chosen_starts[N, 3]`` is ``candidates[chosen]``;
    ``scores[L]`` the selector's scores (predicted success probability); ``online_ms`` the wall
    time of drawing, scoring and choosing (ms)."""

    chosen: int
    chosen_starts: np.ndarray
    scores: np.ndarray
    candidates: np.ndarray
    online_ms: float

    def to_dict(self) -> dict:
        return {"chosen": int(self.chosen), "chosen_starts": self.chosen_starts.tolist(),
                "scores": [float(s) for s in self.scores],
                "candidates": self.candidates.tolist(), "online_ms": float(self.online_ms)}


def check_scene(starts, goals, fixed, n_vehicles: int | None = None,
                arena: TrainingArena | None = None):
    """``(starts[N, 3], goals[N, 2], fixed[N] bool)`` as arrays, headings wrapped to
    ``[-pi, pi)``, or :class:`SceneError` (module docstring: what is refused)."""
    try:
        starts = np.asarray(starts, dtype=float)
        goals = np.asarray(goals, dtype=float)
    except (TypeError, ValueError) as error:
        raise SceneError(f"starts and goals must be numbers: {error}") from error
    if starts.ndim != 2 or starts.shape[1] != 3:
        raise SceneError(f"starts must have shape [N, 3] (qx, qy, th), got {starts.shape}")
    n = starts.shape[0]
    if goals.shape != (n, 2):
        raise SceneError(f"goals must have shape [{n}, 2] (one per start), got {goals.shape}")
    fixed = np.zeros(n, dtype=bool) if fixed is None else np.asarray(fixed)
    if fixed.shape != (n,) or not (fixed.dtype == bool or np.isin(fixed, (0, 1)).all()):
        raise SceneError(f"fixed must be {n} booleans (one per vehicle), got {fixed.tolist()}")
    if not (np.isfinite(starts).all() and np.isfinite(goals).all()):
        raise SceneError("starts and goals must be finite (no NaN or infinity)")
    if n_vehicles is not None and n != n_vehicles:
        raise SceneError(f"the scene has N = {n} vehicles, the selector was trained for "
                         f"N = {n_vehicles}")
    starts = starts.copy()
    heading = starts[:, 2]
    inside = (heading >= -np.pi) & (heading < np.pi)  # kept bit for bit: a fixed start stays
    starts[:, 2] = np.where(inside, heading, wrap_angle(heading))  # th + 2 pi k: the same heading
    if arena is not None:
        _check_in_arena(starts, goals, arena)
    return starts, goals, fixed.astype(bool)


def _check_in_arena(starts, goals, arena: TrainingArena) -> None:
    """:class:`SceneError` for the first start or goal outside the arena, or the first pair of
    starts closer than its danger radius."""
    for what, points in (("start", starts[:, :2]), ("goal", goals)):
        distance = np.hypot(points[:, 0], points[:, 1])
        outside = np.flatnonzero(distance > arena.radius)
        if outside.size:
            k = int(outside[0])
            raise SceneError(f"the {what} of vehicle {k} lies {distance[k]:.4g} m from the origin, "
                             f"outside the training arena (radius {arena.radius:.4g} m): the "
                             "selector cannot judge a scene unlike its training scenes")
    if arena.danger_radius is not None and len(starts) > 1:
        gaps = np.hypot(*(starts[:, None, :2] - starts[None, :, :2]).transpose(2, 0, 1))
        i, j = np.triu_indices(len(starts), k=1)
        close = np.flatnonzero(gaps[i, j] < arena.danger_radius)
        if close.size:
            a, b = int(i[close[0]]), int(j[close[0]])
            raise SceneError(f"vehicles {a} and {b} start {gaps[a, b]:.4g} m apart, closer than "
                             f"the danger radius {arena.danger_radius:.4g} m: they are in "
                             "conflict before the first step")


def draw_scene_candidates(starts, fixed, n_candidates: int = DEFAULT_CANDIDATES, seed: int = 0,
                          box_xy: float = 3.0, box_heading: float = np.pi / 5.0) -> np.ndarray:
    """``candidates[L, N, 3]``: ``L`` draws in the box about the proposed starts, fixed vehicles
    at their proposed start (:func:`safeinit.sim.scenarios.draw_in_box`)."""
    if int(n_candidates) != n_candidates or n_candidates < 1:
        raise SceneError(f"n_candidates must be a positive integer, got {n_candidates!r}")
    rng = np.random.default_rng(np.random.SeedSequence(int(seed)))
    repeated = np.broadcast_to(np.asarray(starts, dtype=float)[None],
                               (int(n_candidates),) + np.shape(starts))
    return draw_in_box(rng, repeated, box_xy, box_heading, movable_mask=~np.asarray(fixed))


def choose_starts(starts, goals, fixed, selector, n_candidates: int = DEFAULT_CANDIDATES,
                  seed: int = 0, box_xy: float = 3.0, box_heading: float = np.pi / 5.0) -> Choice:
    """Draw ``n_candidates`` start sets for the scene, score them with ``selector`` (a
    :class:`LoadedSelector` or anything with ``score(candidates[R, L, N, 3], goals[R, N, 2],
    fixed[R, N])``) and return the :class:`Choice`."""
    n_expected = getattr(selector, "n_vehicles", None)
    scorer = getattr(selector, "selector", selector)
    train_n = getattr(selector, "train_n", None)
    starts, goals, fixed = check_scene(starts, goals, fixed, n_expected,
                                       None if train_n else getattr(selector, "arena", None))
    if train_n:  # one selector for any N: its range of N, and the arena of this scene's N
        try:
            check_team_size(len(starts), train_n, "the scene")
        except ValueError as error:
            raise SceneError(str(error)) from None
        _check_in_arena(starts, goals, TrainingArena.of(len(starts), selector.scenario,
                                                        selector.danger_radius))
    started = time.perf_counter()
    candidates = draw_scene_candidates(starts, fixed, n_candidates, seed, box_xy, box_heading)
    scores = np.asarray(scorer.score(candidates[None], goals[None], fixed[None]))[0]
    chosen = int(np.argmax(scores))  # ties to the lowest index
    online_ms = 1000.0 * (time.perf_counter() - started)
    return Choice(chosen=chosen, chosen_starts=candidates[chosen].copy(), scores=scores,
                  candidates=candidates, online_ms=online_ms)


# --------------------------------------------------------------------------------------------
# loading
# --------------------------------------------------------------------------------------------
def _feature_map_of_report(report: dict, source: str) -> dict:
    if "feature_map" in report:
        return dict(report["feature_map"])
    if "heading_encoding" in report:  # a model of training.models (rule train_<model>)

        return {"map": "ccw", "reference": report.get("reference", DEFAULT_REFERENCE),
                "heading_encoding": report["heading_encoding"]}
    raise SelectorNotFound(f"{source}: its report names no feature map")


def _grid_for(feature_map: dict, grid, default_path: Path | None, source: str):
    if feature_map.get("map") not in FEATURE_MAPS_ON_GRID:
        return None
    if grid is not None and not isinstance(grid, (str, Path)):
        return grid
    path = Path(grid) if grid is not None else default_path
    if path is None or not path.is_file():
        raise FileNotFoundError(f"{source} scores {feature_map.get('map')} features and needs the "
                                f"setting's value grid: pass --grid (looked for {path})")
    from safeinit.reach.value_grid import load_value_grid  # lazy: numba

    meta = {k: feature_map[k] for k in ("speed", "danger_radius") if k in feature_map}
    return load_value_grid(path, expected=meta)


def _danger_radius(feature_map: dict, loaded_grid, grid, default_grid: Path | None,
                   *recorded) -> float | None:
    """The danger radius (m): the feature map's, else the first of ``recorded`` that is known
    (an explicit value, the registered run's parameter), else the value grid's metadata (the
    grid loaded, or only the metadata of the grid file given or beside the store)."""
    for value in (feature_map.get("danger_radius"), *recorded):
        if value is not None:
            return float(value)
    if loaded_grid is not None and "danger_radius" in loaded_grid.metadata:
        return float(loaded_grid.metadata["danger_radius"])
    path = Path(grid) if isinstance(grid, (str, Path)) else default_grid
    if path is not None and path.is_file():
        try:
            with np.load(path) as data:  # the metadata entry only: no grid is read
                return float(json.loads(str(data["metadata"]))["danger_radius"])
        except (OSError, ValueError, KeyError):
            return None
    return None


def _warm_up(selector, n) -> None:
    """One untimed scoring of a made-up scene of ``n`` vehicles: loading the compiled kernels
    (numba's cache) is a load cost, not an online one."""
    if n is None:
        return
    angles = 2.0 * np.pi * np.arange(int(n)) / int(n)
    starts = np.stack([10 * np.cos(angles), 10 * np.sin(angles), angles + np.pi], axis=-1)
    selector.score(starts[None, None], -starts[None, :, :2], np.zeros((1, int(n)), dtype=bool))


def _arena(n, report: dict, danger_radius) -> TrainingArena | None:
    return None if n is None else TrainingArena.of(int(n), report.get("scenario"), danger_radius)


def _judged_scenes(selector, n, report: dict, danger_radius) -> dict:
    """Warm ``selector`` up on a scene of its N (an any-N one: its largest training N) and give
    the :class:`LoadedSelector` fields of the scenes it judges: its N and arena, or an any-N
    one's training N, scenario geometry and danger radius (m)."""
    train_n = [int(k) for k in report.get("train_n") or []] or None
    _warm_up(selector, n if n is not None or not train_n else max(train_n))
    return {"n_vehicles": int(n) if n is not None else None,
            "arena": _arena(n, report, danger_radius), "train_n": train_n,
            "scenario": report.get("scenario"), "danger_radius": danger_radius}


def load_file_selector(model_path, report_path, grid=None, name: str | None = None,
                       danger_radius: float | None = None) -> LoadedSelector:
    """A selector of any kind from its model file (``.pt`` / ``.skops``) and report JSON (the one
    ``train_selector`` or ``train_<model>`` wrote beside it), warmed up (``load_ms`` includes
    loading its compiled kernels). ``danger_radius`` (m) is for a model whose report records
    none (module docstring)."""
    started = time.perf_counter()
    report = read_json(report_path)
    feature_map = _feature_map_of_report(report, str(report_path))
    name = name or str(report.get("selector", "selector"))
    setting = report.get("setting")
    parents = Path(model_path).resolve().parents
    # <output>/selectors/<setting>/N<n>/<name>.pt; an any-N one: <output>/selectors/<setting>/
    up = 2 if report.get("train_n") else 3
    default_grid = (parents[up] / "value_grids" / f"{setting}.npz"
                    if setting and len(parents) > up else None)
    loaded_grid = _grid_for(feature_map, grid, default_grid, str(model_path))
    selector = FeatureModelSelector(name, load_scoring_model(Path(model_path)), feature_map,
                                    grid=loaded_grid)
    radius = _danger_radius(feature_map, loaded_grid, grid, default_grid, danger_radius)
    judged = _judged_scenes(selector, report.get("n_vehicles"), report, radius)
    return LoadedSelector(selector=selector, source=str(model_path),
                          load_ms=1000.0 * (time.perf_counter() - started), name=name, **judged)


def load_registered_selector(tracking_uri: str, name: str, alias: str | None = None,
                             version: int | None = None, grid=None,
                             danger_radius: float | None = None) -> LoadedSelector:
    """A selector of any kind from the registry: version ``version`` of ``name``, else the one
    ``alias`` (default ``newest``) points at. The value grid (interaction and set features)
    defaults to ``<folder above the store>/value_grids/<setting>.npz``. A local sqlite store is
    read directly (:func:`safeinit.tracking.registered_files`: no MLflow import), any other
    through MLflow; the weights are verified against the registration either way."""
    started = time.perf_counter()
    alias = alias or tracking.DEFAULT_ALIAS
    label = f"registered model {name!r} " + (f"version {version}" if version is not None
                                             else f"alias {alias!r}")
    try:
        files = tracking.registered_files(tracking_uri, name, alias=alias, version=version)
    except tracking.NotReadableDirectly:
        found = _through_mlflow(tracking_uri, name, alias, version, label)
    except LookupError as error:
        raise SelectorNotFound(str(error)) from None
    else:
        reports = sorted((files.run_artifacts / "metrics").glob("*.json"))
        found = (files.version, files.run_id, load_scoring_model(files.weights),
                 reports[0] if reports else None, files.model_tags, files.run_params)
    registered_version, run_id, model, report_path, model_tags, run_params = found
    if report_path is None:
        raise SelectorNotFound(f"{label}: its training run {run_id} has no report "
                               "artifact (metrics/*.json) naming the feature map")
    report = read_json(report_path)
    feature_map = _feature_map_of_report(report, label)
    setting = model_tags.get("setting", report.get("setting"))
    default_grid = (tracking.sqlite_database_path(tracking_uri).resolve().parents[1]
                    / "value_grids" / f"{setting}.npz") if setting else None
    loaded_grid = _grid_for(feature_map, grid, default_grid, label)
    selector = FeatureModelSelector(name, model, feature_map, grid=loaded_grid)
    radius = _danger_radius(feature_map, loaded_grid, grid, default_grid, danger_radius,
                            run_params.get("danger_radius"))
    judged = _judged_scenes(selector, model_tags.get("n_vehicles", report.get("n_vehicles")),
                            report, radius)
    return LoadedSelector(selector=selector, source=f"models:/{name}/{registered_version}",
                          load_ms=1000.0 * (time.perf_counter() - started), name=name,
                          version=registered_version, **judged)


def _through_mlflow(tracking_uri: str, name: str, alias: str, version: int | None, label: str):
    """``(version, run id, model, report path or None, model tags, run params)`` of a
    registered selector, read through MLflow (a store :func:`safeinit.tracking.registered_files`
    cannot read)."""
    import mlflow
    from mlflow.exceptions import MlflowException

    try:
        registered = tracking.load_registered_model(tracking_uri, name, alias=alias,
                                                    version=version, load=load_scoring_model)
    except MlflowException as error:
        known = _known_models(tracking_uri)
        raise SelectorNotFound(f"{label} not found in {tracking_uri}"
                               + (f" (registered: {', '.join(known)})" if known else "")
                               + f": {error.message if hasattr(error, 'message') else error}") \
            from error
    client = mlflow.MlflowClient(tracking_uri=tracking_uri, registry_uri=tracking_uri)
    reports = [a.path for a in client.list_artifacts(registered.run_id, "metrics")
               if a.path.endswith(".json")]
    local = (mlflow.artifacts.download_artifacts(run_id=registered.run_id,
                                                 artifact_path=reports[0]) if reports else None)
    return (registered.version, registered.run_id, registered.model, local,
            dict(client.get_registered_model(name).tags),
            dict(client.get_run(registered.run_id).data.params))


def _known_models(tracking_uri: str) -> list[str]:
    try:
        import mlflow

        client = mlflow.MlflowClient(tracking_uri=tracking_uri, registry_uri=tracking_uri)
        return sorted(m.name for m in client.search_registered_models())
    except Exception:  # noqa: BLE001 - only a hint in an error message
        return []
