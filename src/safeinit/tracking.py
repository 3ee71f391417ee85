"""MLflow 3 tracking: store creation, training runs, registered model versions, evaluation runs.

Facts this module is built on (docs/PIPELINE.md, measured with MLflow 3.18):
- The store is a sqlite database given by an explicit URI (``mlflow.tracking_uri`` in the
  config, e.g. ``sqlite:///results/mlflow/mlflow.db``, relative to the working directory).
  Two processes that first touch a brand-new store at once both run the schema migration and
  fail, so ``init_store`` creates it once (a workflow rule of its own, with a marker file) and the
  logging functions refuse to create it. Once it exists, concurrent runs and registrations work.
- Artifacts go to ``<folder of the database>/artifacts`` (``init_store`` sets the experiment's
  artifact location there, as an absolute path: the store cannot be moved).
- Registered version numbers follow the order in which jobs finish, so every function returns
  the run id and version, and an alias (``newest`` by default; ``latest`` is reserved by
  MLflow) marks the most recent registration.
- torch models are logged with ``serialization_format="pickle"`` (the default ``pt2`` needs an
  input example and loads back as a GraphModule); the pickled module is
  ``safeinit.models.StandardizedNetwork``, so loading it needs ``safeinit`` importable.
  scikit-learn models are logged with skops. ``pip_requirements`` are always given explicitly
  (inferring them runs a subprocess, ~9 s).
- Telemetry is on by default; this module sets ``MLFLOW_DISABLE_TELEMETRY=true`` before mlflow is
  imported. mlflow itself is imported inside the functions (the import takes ~2 s).

These functions point mlflow's process-wide tracking and registry URIs at the given store.

The UI: ``MLFLOW_SERVER_ENABLE_JOB_EXECUTION=false mlflow ui --backend-store-uri
sqlite:///results/mlflow/mlflow.db --host 127.0.0.1 --port 5000 --workers 1``.
"""

from __future__ import annotations

import math
import os
import re
import time
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

os.environ["MLFLOW_DISABLE_TELEMETRY"] = "true"

# MLflow reserves the alias "latest" (``models:/NAME/latest`` already means the highest version),
# so the alias that follows the newest registration is called "newest".
DEFAULT_ALIAS = "newest"
MODEL_ARTIFACT_NAME = "model"
MODEL_FILE_ARTIFACT_DIR = "model_file"
_SQLITE_PREFIX = "sqlite:///"
_BATCH_LIMITS = {"params": 100, "tags": 100, "metrics": 1000}
_UNSAFE_KEY_CHARACTERS = re.compile(r"[^0-9A-Za-z_\-. /:]")


class TrackingStoreError(RuntimeError):
    """The tracking store is missing, not initialised, or lacks the experiment."""


# --------------------------------------------------------------------------------------------
# Store
# --------------------------------------------------------------------------------------------

def sqlite_database_path(tracking_uri: str) -> Path:
    """Filesystem path of a ``sqlite:///PATH`` URI (relative to the working directory unless
    ``PATH`` starts with ``/``, i.e. ``sqlite:////abs/path``)."""
    if not tracking_uri.startswith(_SQLITE_PREFIX) or tracking_uri == _SQLITE_PREFIX:
        raise ValueError(f"expected a sqlite:///PATH tracking URI, got {tracking_uri!r}")
    return Path(tracking_uri[len(_SQLITE_PREFIX):])


def default_artifact_location(tracking_uri: str) -> str:
    """``file://`` URI of ``<folder of the database>/artifacts`` (absolute)."""
    return (sqlite_database_path(tracking_uri).parent.resolve() / "artifacts").as_uri()


def init_store(tracking_uri: str, experiment: str, artifact_location: str | None = None) -> str:
    """Create the sqlite store (schema migration) and the experiment if they do not exist, and
    return the experiment id. Call it once, from one process, before any logging job.

    A new store is built under a temporary name beside the final one and renamed into place once
    the migration and the experiment are complete, so a job killed half-way leaves no
    half-migrated database that a later run would take for a store.
    """
    from mlflow import MlflowClient

    database = sqlite_database_path(tracking_uri)
    database.parent.mkdir(parents=True, exist_ok=True)
    location = artifact_location or default_artifact_location(tracking_uri)
    if database.is_file():
        client = MlflowClient(tracking_uri=tracking_uri, registry_uri=tracking_uri)
        existing = client.get_experiment_by_name(experiment)
        if existing is not None:
            return existing.experiment_id
        return client.create_experiment(experiment, artifact_location=location)
    building = database.with_name(f".{database.name}.{os.getpid()}.building")
    building.unlink(missing_ok=True)
    building_uri = _SQLITE_PREFIX + str(building)
    try:
        client = MlflowClient(tracking_uri=building_uri, registry_uri=building_uri)
        experiment_id = client.create_experiment(experiment, artifact_location=location)
        os.replace(building, database)
    finally:
        building.unlink(missing_ok=True)
    return experiment_id


def _client(tracking_uri: str):
    """A client on an existing store, with mlflow's fluent API pointed at it too."""
    import mlflow

    database = sqlite_database_path(tracking_uri)
    if not database.is_file():
        raise TrackingStoreError(f"tracking store {database} does not exist: run init_store "
                                 "first (never let logging jobs create it concurrently)")
    from .verify import check_sqlite_store
    check_sqlite_store(database)  # a truncated store: name it and say how to recover
    mlflow.set_tracking_uri(tracking_uri)
    mlflow.set_registry_uri(tracking_uri)
    return mlflow.MlflowClient(tracking_uri=tracking_uri, registry_uri=tracking_uri)


def _experiment_id(client, experiment: str) -> str:
    found = client.get_experiment_by_name(experiment)
    if found is None:
        raise TrackingStoreError(f"experiment {experiment!r} is not in the store: run "
                                 "init_store first")
    return found.experiment_id


# --------------------------------------------------------------------------------------------
# Flattening and batched logging
# --------------------------------------------------------------------------------------------

def flatten(nested: Mapping[str, Any], prefix: str = "", separator: str = ".") -> dict[str, Any]:
    """``{"a": {"b": 1}, "c": 2}`` -> ``{"a.b": 1, "c": 2}``; non-dict values are kept as they
    are (lists included). Keys are made MLflow-safe (other characters become ``_``)."""
    flat: dict[str, Any] = {}
    for key, value in nested.items():
        name = f"{prefix}{separator}{key}" if prefix else str(key)
        if isinstance(value, Mapping):
            flat.update(flatten(value, name, separator))
        else:
            flat[_UNSAFE_KEY_CHARACTERS.sub("_", name)] = value
    return flat


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


def _log_batched(client, run_id: str, params: Mapping[str, Any] = (), metrics: Iterable = (),
                 tags: Mapping[str, Any] = ()) -> None:
    """Log params (as strings), ``mlflow.entities.Metric`` objects and tags, chunked to the
    store's per-call limits."""
    from mlflow.entities import Param, RunTag

    entities = {
        "params": [Param(key, str(value)) for key, value in dict(params).items()],
        "metrics": list(metrics),
        "tags": [RunTag(key, str(value)) for key, value in dict(tags).items()],
    }
    for kind, items in entities.items():
        limit = _BATCH_LIMITS[kind]
        for start in range(0, len(items), limit):
            client.log_batch(run_id, **{kind: items[start:start + limit]})


def _metric(key: str, value: Any, step: int = 0, timestamp: int | None = None):
    from mlflow.entities import Metric

    stamp = int(time.time() * 1000) if timestamp is None else timestamp
    return Metric(key=key, value=float(value), timestamp=stamp, step=int(step))


def _history_metrics(history: Iterable[Mapping[str, Any]]) -> list:
    """Per-epoch step metrics: every numeric entry but ``epoch``, with ``step = epoch``."""
    stamp = int(time.time() * 1000)
    metrics = []
    for index, record in enumerate(history):
        step = int(record.get("epoch", index + 1))
        metrics += [_metric(key, value, step, stamp) for key, value in record.items()
                    if key != "epoch" and _is_number(value)]
    return metrics


# --------------------------------------------------------------------------------------------
# Training runs and registered models
# --------------------------------------------------------------------------------------------

def _pinned(*distributions: str) -> list[str]:
    return [f"{name}=={metadata.version(name).split('+')[0]}" for name in distributions]


def _log_model_flavor(model, registered_name: str):
    """Log ``model`` (a fitted safeinit model) under the active run and register a version.
    Returns mlflow's ``ModelInfo``."""
    import mlflow
    from mlflow.models import ModelSignature
    from mlflow.types import Schema, TensorSpec

    n_features = int(model.n_features_in_)
    if model.kind == "mlp":
        signature = ModelSignature(inputs=Schema([TensorSpec(np.dtype("float32"), (-1, n_features))]),
                                   outputs=Schema([TensorSpec(np.dtype("float32"), (-1, 1))]))
        return mlflow.pytorch.log_model(
            model.torch_module(), name=MODEL_ARTIFACT_NAME, serialization_format="pickle",
            signature=signature, registered_model_name=registered_name,
            pip_requirements=_pinned("torch", "numpy", "mlflow"))
    from safeinit.models import SKOPS_TRUSTED_TYPES

    signature = ModelSignature(inputs=Schema([TensorSpec(np.dtype("float64"), (-1, n_features))]),
                               outputs=Schema([TensorSpec(np.dtype("float64"), (-1, 2))]))
    return mlflow.sklearn.log_model(
        model.estimator_, name=MODEL_ARTIFACT_NAME, serialization_format="skops",
        skops_trusted_types=list(SKOPS_TRUSTED_TYPES), pyfunc_predict_fn="predict_proba",
        signature=signature, registered_model_name=registered_name,
        pip_requirements=_pinned("scikit-learn", "skops", "numpy", "mlflow"))


def log_training_run(tracking_uri: str, experiment: str, run_name: str, params: Mapping[str, Any],
                     history: Iterable[Mapping[str, Any]], metrics: Mapping[str, Any],
                     dataset_info: Mapping[str, Any], model, model_file, registered_name: str,
                     alias: str = DEFAULT_ALIAS, tags: Mapping[str, Any] | None = None) -> dict:
    """Record one training job and register its model.

    params: nested config dicts are flattened (``training.mlp.epochs``). history: per-epoch
    records (``models.MLPClassifier.history_``), logged as step metrics. metrics: e.g. the
    validation ``classification_metrics`` (flattened, step 0). dataset_info: numeric entries
    (size, success rate, ...) become metrics ``dataset.<key>``, the others params
    ``dataset.<key>``. model_file: the file from ``models.save_model``, logged as an artifact
    under ``model_file/``. The model is logged with its flavour and registered as a new version of
    ``registered_name``; ``alias`` then points at the highest version of that name.

    Returns ``{"run_id", "experiment_id", "registered_name", "model_version" (int), "model_uri"}``.
    """
    import mlflow

    client = _client(tracking_uri)
    experiment_id = _experiment_id(client, experiment)
    dataset = flatten(dataset_info, "dataset")
    all_tags = {"safeinit.stage": "training", "safeinit.model_kind": model.kind,
                **dict(tags or {})}
    with mlflow.start_run(experiment_id=experiment_id, run_name=run_name) as run:
        run_id = run.info.run_id
        _log_batched(
            client, run_id,
            params={**flatten(params), **{k: v for k, v in dataset.items() if not _is_number(v)}},
            metrics=_history_metrics(history)
            + [_metric(k, v) for k, v in flatten(metrics).items() if _is_number(v)]
            + [_metric(k, v) for k, v in dataset.items() if _is_number(v)],
            tags=all_tags)
        mlflow.log_artifact(str(model_file), artifact_path=MODEL_FILE_ARTIFACT_DIR)
        info = _log_model_flavor(model, registered_name)
    version = int(info.registered_model_version)
    _point_alias_at_highest_version(client, registered_name, alias)
    client.set_model_version_tag(registered_name, str(version), "safeinit.run_name", run_name)
    return {"run_id": run_id, "experiment_id": experiment_id, "registered_name": registered_name,
            "model_version": version, "model_uri": f"models:/{registered_name}/{version}"}


def _point_alias_at_highest_version(client, name: str, alias: str) -> None:
    """Set ``alias`` to the highest version of ``name`` (not simply our own version: with
    concurrent jobs another one may have registered a later version meanwhile). Best effort: two
    jobs finishing within milliseconds of each other can still leave the alias one behind; the
    returned version numbers are what the workflow should rely on."""
    versions = client.search_model_versions(f"name = '{name}'")
    highest = max(int(v.version) for v in versions)
    client.set_registered_model_alias(name, alias, str(highest))


@dataclass
class RegisteredModel:
    """A registered model version loaded back from the store, with ``predict_proba``."""

    name: str
    version: int
    run_id: str
    flavor: str  # "pytorch" or "sklearn"
    model: Any

    def predict_proba(self, X, threads: int = 1) -> np.ndarray:
        """``[n, 2]`` float64 ``(1 - p, p)`` exactly as ``models.*.predict_proba`` computes it
        (``threads`` torch threads for the network)."""
        from safeinit.models import predict_with_network

        X = np.asarray(X, dtype=float)
        if self.flavor == "pytorch":
            p = predict_with_network(self.model, X, threads)
        else:
            proba = self.model.predict_proba(X)
            p = proba[:, list(self.model.classes_).index(1)].astype(float)
        return np.stack([1.0 - p, p], axis=1)


def load_registered_model(tracking_uri: str, name: str, alias: str = DEFAULT_ALIAS,
                          version: int | None = None) -> RegisteredModel:
    """Load version ``version`` of registered model ``name``, or (``version=None``) the version
    that ``alias`` points at."""
    import mlflow

    client = _client(tracking_uri)
    if version is None:
        version = client.get_model_version_by_alias(name, alias)
    else:
        version = client.get_model_version(name, str(int(version)))
    uri = f"models:/{name}/{version.version}"
    flavors = mlflow.models.get_model_info(uri).flavors
    if "pytorch" in flavors:
        flavor, loaded = "pytorch", mlflow.pytorch.load_model(uri, map_location="cpu").eval()
    elif "sklearn" in flavors:
        flavor, loaded = "sklearn", mlflow.sklearn.load_model(uri)
    else:
        raise TrackingStoreError(f"{uri} has neither a pytorch nor a sklearn flavour: "
                                 f"{sorted(flavors)}")
    return RegisteredModel(name=name, version=int(version.version), run_id=version.run_id,
                           flavor=flavor, model=loaded)


# --------------------------------------------------------------------------------------------
# Evaluation runs
# --------------------------------------------------------------------------------------------

def log_evaluation_run(tracking_uri: str, experiment: str, run_name: str,
                       metrics: Mapping[str, Any], artifacts: Iterable = (),
                       model_name: str | None = None, model_version: int | None = None,
                       params: Mapping[str, Any] | None = None,
                       tags: Mapping[str, Any] | None = None) -> dict:
    """Record one evaluation job.

    metrics: nested dict of cell metrics, flattened to keys such as
    ``N4.fixed2.learned.p_s``; non-numeric and infinite entries are skipped, NaN is kept. artifacts: files
    (tables, figures) logged under ``tables/``. model_name / model_version: the registered
    model that chose the candidates, recorded as tags ``safeinit.model_name``,
    ``safeinit.model_version`` and param ``model_uri``. Returns ``{"run_id", "experiment_id"}``.
    """
    import mlflow

    client = _client(tracking_uri)
    experiment_id = _experiment_id(client, experiment)
    all_params = flatten(params or {})
    all_tags = {"safeinit.stage": "evaluation", **dict(tags or {})}
    if model_name is not None:
        all_tags["safeinit.model_name"] = model_name
        if model_version is not None:
            all_tags["safeinit.model_version"] = int(model_version)
            all_params["model_uri"] = f"models:/{model_name}/{int(model_version)}"
    cell_metrics = [_metric(k, v) for k, v in flatten(metrics).items()
                    if _is_number(v) and not math.isinf(float(v))]
    with mlflow.start_run(experiment_id=experiment_id, run_name=run_name) as run:
        _log_batched(client, run.info.run_id, params=all_params, metrics=cell_metrics,
                     tags=all_tags)
        for path in artifacts:
            mlflow.log_artifact(str(path), artifact_path="tables")
    return {"run_id": run.info.run_id, "experiment_id": experiment_id}
