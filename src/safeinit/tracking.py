"""MLflow 3 tracking: store creation, training runs, registered model versions, evaluation runs.

Facts this module is built on (measured with MLflow 3.18):
- The store is a sqlite database given by an explicit URI (``mlflow.tracking_uri`` in the
  config, e.g. ``sqlite:///results/mlflow/mlflow.db``, relative to the working directory).
  Two processes that first touch a brand-new store at once both run the schema migration and
  fail, so ``init_store`` creates it once (a workflow rule of its own, with a marker file): it
  builds the store under a temporary name and ``os.link``s it into place, which fails if a store
  is already there; a second creator then uses the first one's store. The logging functions
  refuse to create a store. Once it exists, concurrent runs and registrations work. The
  ``Default`` experiment that the migration makes is deleted.
- Artifacts go to ``<folder of the database>/artifacts`` (an absolute path: the store cannot be
  moved).
- **No pickle.** A model is registered as its safe weights file, the ``.pt`` or ``.skops`` that
  ``safeinit.models.save_model`` wrote, behind a ``python_function`` flavour whose
  ``loader_module`` is this module (``_load_pyfunc`` calls ``models.load_model``:
  ``torch.load(weights_only=True)`` or skops with an allow-list). ``mlflow.pyfunc.load_model``
  therefore imports safeinit and unpickles nothing; ``load_registered_model`` does not even use
  it: it reads the ``MLmodel`` file, refuses any other flavour (mlflow's own ``pytorch`` flavour
  unpickles the module; ``python_model`` pyfuncs are cloudpickles) with ``UnsafeModelError``
  naming the model and version, checks the file's SHA-256 against the version's tag, and loads it
  with ``models.load_model``. ``pip_requirements`` are given explicitly (inferring them runs a
  subprocess, ~9 s).
- **Idempotent writes.** Every run carries a key (tag ``safeinit.run_key``: SHA-256 of the
  experiment, the rule, its wildcards, the SHA-256 of every input file and the logged params,
  ``run_key``). A logging call whose key already has a ``FINISHED`` run returns that run instead
  of adding one; ``RUNNING`` runs of the key (left by a killed job) become ``KILLED``. A version is
  registered at most once per model file checksum (version tag ``safeinit.model_sha256``); a
  duplicate left by two processes racing is deleted again (the lowest version wins).
- Registered version numbers follow the order in which jobs finish, so every function returns the
  run id and version, and an alias (``newest`` by default; ``latest`` is reserved by MLflow) marks
  the highest version.
- Telemetry is on by default; this module sets ``MLFLOW_DISABLE_TELEMETRY=true`` before mlflow is
  imported. mlflow itself is imported inside the functions (the import takes ~2 s).

- **The store after a crash.** A writer killed inside a transaction leaves a hot journal
  (``mlflow.db-journal``); :func:`check_sqlite_store` rolls it back (a read-write open under
  :func:`store_lock`) instead of calling the store damaged, and ``init_store`` deletes a journal
  left beside a store that no longer exists. :func:`store_files` lists what a store consists of.
- **One store per output folder.** :func:`claim_store` records the output folder in an
  experiment tag; a writer from another folder is refused (shared registered names would move
  each other's alias).

Training runs log params such as ``training.mlp.hidden_units``, ``train_time_s`` and
``data.size``, per-epoch step metrics ``train_loss`` / ``val_loss``, validation metrics
``val.auc``, ``val.accuracy``, ``val.brier``, ``val.log_loss`` and ``dataset.*``, and the
training data as a dataset input (:class:`DatasetRecord`). Evaluation runs log metrics pooled
over the cells of one N (:func:`evaluation_summary`), step metrics ``by_N_fixed.*`` and the
per-cell table; selector runs the pooled :data:`SELECTOR_METRICS`, step metrics ``by_N.*``
(step = N) and the per-cell table (see ``workflow/scripts/track_setting.py``).

These functions point mlflow's process-wide tracking and registry URIs at the given store.

The UI: ``MLFLOW_SERVER_ENABLE_JOB_EXECUTION=false mlflow ui --backend-store-uri
sqlite:///results/mlflow/mlflow.db --host 127.0.0.1 --port 5000 --workers 1``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import re
import sqlite3
import subprocess
import time
import uuid
from contextlib import contextmanager
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any, Iterable, Mapping
from urllib.parse import unquote, urlparse

import numpy as np
import yaml

from safeinit.core.io import DataFileError
from safeinit.core.portable import kernels_pinned
from safeinit.models.kinds import load_model, loaded_kind

os.environ["MLFLOW_DISABLE_TELEMETRY"] = "true"

# MLflow reserves the alias "latest" (``models:/NAME/latest`` already means the highest version),
# so the alias that follows the newest registration is called "newest".
DEFAULT_ALIAS = "newest"
MODEL_FILE_ARTIFACT_DIR = "model_file"
LOADER_MODULE = "safeinit.tracking"
RUN_KEY_TAG = "safeinit.run_key"
MODEL_SHA_TAG = "safeinit.model_sha256"
OWNER_TAG = "safeinit.output_dir"  # experiment tag: the output folder the store belongs to
OWNER_CONFIG_TAG = "safeinit.owner_config_sha256"  # the config it was claimed with
KERNELS_TAG = "safeinit.kernels"  # portable | native (SAFEINIT_NATIVE_KERNELS=1)
# The UI opens a "model training" experiment on its runs table (not the GenAI traces page).
EXPERIMENT_TAGS = {
    "mlflow.experimentKind": "custom_model_development",
    "mlflow.note.content": "safeinit: one training run per (setting, N, model) with its registered "
                           "model version, one evaluation run per (setting, N) and one summary "
                           "run per (setting, selector) whose by_N.* metrics chart p_s and the gap "
                           "closed against N (search tags.safeinit.stage = "
                           "'selector_evaluation', then the chart view). Runs are tagged with the "
                           "git commit and the config digest.",
}
_SQLITE_PREFIX = "sqlite:///"
_SIDECAR_SUFFIXES = ("-journal", "-wal", "-shm", ".lock")
_BATCH_LIMITS = {"params": 100, "tags": 100, "metrics": 1000}
_UNSAFE_KEY_CHARACTERS = re.compile(r"[^0-9A-Za-z_\-. /:]")
# What a registered model declares: mlflow, the libraries its file needs and those that
# ``safeinit.tracking`` (its loader module, shipped as the model's code path) imports
_LOADER_REQUIREMENTS = ("mlflow", "numpy", "pandas", "pyarrow", "scipy", "scikit-learn", "skops")
# a .pt file may hold a set network, whose module imports the numba kernels of the set features
_REQUIREMENTS = {".pt": (*_LOADER_REQUIREMENTS, "torch", "numba"), ".skops": _LOADER_REQUIREMENTS}


class TrackingStoreError(RuntimeError):
    """The tracking store is missing, not initialised, or lacks the experiment."""


class UnsafeModelError(TrackingStoreError):
    """A registered model version is not a safeinit weights file (loading it could run code)."""


# --------------------------------------------------------------------------------------------
# Provenance: git commit, config digest, run keys
# --------------------------------------------------------------------------------------------

def store_files(path) -> list[Path]:
    """Every file that belongs to the SQLite store ``path``: the database, its rollback journal
    (``-journal``), write-ahead log and shared memory (``-wal``, ``-shm``), its lock file
    (``.lock``) and its marker ``store.json`` beside it. Deleting a store means deleting all of
    them: a journal left beside a new database of the same name is "rolled back" into it and
    corrupts it at creation."""
    path = Path(path)
    return [path, *(path.with_name(path.name + suffix) for suffix in _SIDECAR_SUFFIXES),
            path.parent / "store.json"]


def store_remedy(path):
    """What to do with a damaged MLflow store ``path`` (its marker is ``store.json`` beside it)."""
    path = Path(path)
    names = ", ".join(f.name for f in store_files(path)[1:-1])
    return (f"delete {path} with its companions in {path.parent} ({names}) and its marker "
            f"{path.parent / 'store.json'} (or run `python -m safeinit.pipeline.verify OUTPUT_DIR "
            f"--repair`), then run the pipeline again: it creates a new "
            f"store and logs every run again (the history in the damaged store is lost)")


@contextmanager
def store_lock(path, timeout_s: float = 60.0):
    """An exclusive ``flock`` on ``<store>.lock`` beside the SQLite file ``path``, held while the
    store is created or its hot journal rolled back (safeinit's own writers take it; MLflow's
    connections rely on SQLite's locking, which already keeps a live writer's journal from being
    rolled back). Raises :class:`TrackingStoreError` after ``timeout_s`` seconds."""
    import fcntl

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_name(path.name + ".lock"), "a+b") as handle:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    raise TrackingStoreError(f"MLflow store {path}: its lock {handle.name} is "
                                             f"held by another process for over {timeout_s:g} s")
                time.sleep(0.05)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def roll_back_hot_journal(path) -> bool:
    """Roll back the journal a killed writer left beside the SQLite file ``path`` (a "hot
    journal": SIGKILL during a write transaction). SQLite does that on the first read-write open;
    a read-only open cannot and fails with "attempt to write a readonly database", which is not
    damage. Done under :func:`store_lock`. Returns whether a journal was there. The store keeps
    every transaction committed before the kill."""
    path = Path(path)
    journal = path.with_name(path.name + "-journal")
    if not journal.is_file() or journal.stat().st_size == 0 or not path.is_file():
        return False  # an empty journal is not hot (SQLite leaves one in DELETE-less modes)
    with store_lock(path):
        connection = sqlite3.connect(str(path), timeout=5.0)
        try:
            connection.execute("SELECT count(*) FROM sqlite_master").fetchone()
        finally:
            connection.close()
    return True


def check_sqlite_store(path):
    """Raise :class:`DataFileError` naming ``path`` and the remedy when the SQLite file ``path``
    is damaged (e.g. truncated: SQLite says "database disk image is malformed"). A store that is
    busy (locked by a writer) is not reported. A hot journal left by a killed writer is rolled
    back first (:func:`roll_back_hot_journal`), so it is never taken for damage. Cost: one read
    of the file (``quick_check``)."""
    path = Path(path)
    try:
        roll_back_hot_journal(path)
        uri = f"{path.resolve().as_uri()}?mode=ro"
        connection = sqlite3.connect(uri, uri=True, timeout=5.0)
        try:
            result = connection.execute("PRAGMA quick_check").fetchone()
        finally:
            connection.close()
    except sqlite3.OperationalError as exc:
        if "locked" in str(exc) or "busy" in str(exc):
            return
        raise DataFileError(f"MLflow store {path}: damaged SQLite database ({exc})",
                            remedy=store_remedy(path)) from None
    except sqlite3.DatabaseError as exc:
        raise DataFileError(f"MLflow store {path}: damaged SQLite database ({exc})",
                            remedy=store_remedy(path)) from None
    if result is None or result[0] != "ok":
        raise DataFileError(f"MLflow store {path}: damaged SQLite database ({result})",
                            remedy=store_remedy(path))


def git_commit(directory) -> str:
    """``git rev-parse HEAD`` of the checkout holding ``directory``; ``"unknown"`` outside one."""
    try:
        done = subprocess.run(["git", "-C", str(directory), "rev-parse", "HEAD"],
                              capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    commit = done.stdout.strip()
    return commit if done.returncode == 0 and re.fullmatch(r"[0-9a-f]{40,64}", commit) else "unknown"


def config_digest(config: Mapping[str, Any]) -> str:
    """SHA-256 of the canonical JSON (sorted keys, no spaces) of a validated config."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def file_sha256(path) -> str:
    """Hex SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def run_key(experiment: str, rule: str, wildcards: Mapping[str, Any], inputs: Iterable = (),
            params: Mapping[str, Any] | None = None) -> str:
    """The identity of one logged run: SHA-256 over the experiment, the rule, its wildcards, the
    SHA-256 of every input file (in the given order, with its file name) and the logged params. A
    rerun with equal key finds the run it logged before."""
    record = {"experiment": experiment, "rule": rule,
              "wildcards": {str(k): str(v) for k, v in dict(wildcards).items()},
              "inputs": [[Path(p).name, file_sha256(p)] for p in inputs],
              "params": params or {}}
    text = json.dumps(record, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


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


def init_store(tracking_uri: str, experiment: str, artifact_location: str | None = None, *,
               output_dir=None, config_digest: str | None = None) -> str:
    """Create the sqlite store (schema migration) and the experiment if they do not exist, and
    return the experiment id. Safe to call from several processes at once: exactly one store is
    created and every caller uses it.

    A new store is built under a temporary name beside the final one (migration, experiment,
    ``Default`` experiment deleted) and hard-linked into place with ``os.link``, which fails if a
    store already exists: a job killed half-way leaves no half-migrated database, and a second
    creator never replaces a store the first one has already logged to. A journal, WAL or
    shared-memory file left beside a store that no longer exists is deleted first (it would be
    replayed into the new database and corrupt it).

    output_dir: the output folder the store belongs to (see :func:`claim_store`); a store that
    another output folder claimed is refused with :class:`TrackingStoreError`. config_digest:
    :func:`config_digest` of that folder's config, recorded with it (shown, not checked: a config
    edit in the same folder is no other owner).
    """
    from mlflow import MlflowClient

    database = sqlite_database_path(tracking_uri)
    database.parent.mkdir(parents=True, exist_ok=True)
    location = artifact_location or default_artifact_location(tracking_uri)
    _remove_stale_builds(database)
    if not _store_exists(database):
        with store_lock(database):
            if not _store_exists(database):
                for orphan in store_files(database)[1:4]:  # -journal, -wal, -shm
                    orphan.unlink(missing_ok=True)
        # a name never used before: mlflow caches its store per URI, so a reused name would
        # reach a cached connection to an earlier (already linked) file
        building = database.with_name(f".{database.name}.{os.getpid()}.{uuid.uuid4().hex}.building")
        building_uri = _SQLITE_PREFIX + str(building)
        try:
            client = MlflowClient(tracking_uri=building_uri, registry_uri=building_uri)
            client.create_experiment(experiment, artifact_location=location)
            _delete_default_experiment(client)
            try:
                os.link(building, database)
            except FileExistsError:
                pass  # another process won: use its store
        finally:
            building.unlink(missing_ok=True)
    check_sqlite_store(database)  # rolls back a killed writer's journal
    client = MlflowClient(tracking_uri=tracking_uri, registry_uri=tracking_uri)
    experiment_id = _get_or_create_experiment(client, experiment, location)
    for key, value in EXPERIMENT_TAGS.items():
        client.set_experiment_tag(experiment_id, key, value)
    if output_dir is not None:
        claim_store(tracking_uri, experiment, output_dir, config_digest)
    return experiment_id


def _owner_label(database: Path, output_dir) -> str:
    """The output folder relative to the store's folder (``..`` for ``OUT/mlflow/mlflow.db``),
    so that a copy of the whole output folder still belongs to its store copy."""
    return Path(os.path.relpath(Path(output_dir).resolve(), database.parent.resolve())).as_posix()


def claim_store(tracking_uri: str, experiment: str, output_dir,
                config_digest: str | None = None) -> None:
    """Record in experiment tags that the store of ``tracking_uri`` belongs to output folder
    ``output_dir`` (tag ``safeinit.output_dir``, relative to the store's folder) with the SHA-256
    of the config that claimed it (``safeinit.owner_config_sha256``), or, when another output folder claimed it
    first, raise :class:`TrackingStoreError` saying how to give this folder its own store.

    Why refuse instead of sharing: the registered names (``safeinit-<setting>-N<n>-<model>``)
    and their alias ``newest`` would be shared too, so a second folder's registration would move
    the first folder's alias away from the version its ``*.mlflow.json`` names."""
    database = sqlite_database_path(tracking_uri)
    mine = _owner_label(database, output_dir)
    client = _client(tracking_uri)
    experiment_id = _experiment_id(client, experiment)
    with store_lock(database):
        tags = client.get_experiment(experiment_id).tags
        owner = tags.get(OWNER_TAG)
        if owner is None:
            client.set_experiment_tag(experiment_id, OWNER_TAG, mine)
            client.set_experiment_tag(experiment_id, OWNER_CONFIG_TAG, str(config_digest or "?"))
            return
    if owner != mine:
        owner_dir = os.path.normpath(database.parent.resolve() / owner)
        own = Path(output_dir).as_posix().rstrip("/")
        raise TrackingStoreError(
            f"MLflow store {database} belongs to the output folder {owner_dir} (config "
            f"SHA-256 {tags.get(OWNER_CONFIG_TAG, '?')[:12]}), not to {Path(output_dir).resolve()}: two output "
            f"folders on one store would share registered names and move each other's alias "
            f"{DEFAULT_ALIAS!r}. Give this folder its own store: set `mlflow: {{tracking_uri: "
            f"sqlite:///{own}/mlflow/mlflow.db}}` in its config file (or --config "
            f"'mlflow={{tracking_uri: sqlite:///{own}/mlflow/mlflow.db, experiment: "
            f"{experiment}}}')")


def _remove_stale_builds(database: Path) -> None:
    """Delete temporary stores of creators that were killed (their process is gone)."""
    for stale in database.parent.glob(f".{database.name}.*.building"):
        try:
            pid = int(stale.name[len(database.name) + 2:].split(".")[0])
            os.kill(pid, 0)
        except ProcessLookupError:
            stale.unlink(missing_ok=True)
        except (ValueError, PermissionError):
            continue


def _store_exists(database: Path) -> bool:
    return database.is_file()


def _delete_default_experiment(client) -> None:
    default = client.get_experiment_by_name("Default")
    if default is not None and default.lifecycle_stage == "active":
        client.delete_experiment(default.experiment_id)


def _get_or_create_experiment(client, experiment: str, location: str) -> str:
    from mlflow.exceptions import MlflowException

    existing = client.get_experiment_by_name(experiment)
    if existing is not None:
        return existing.experiment_id
    try:
        return client.create_experiment(experiment, artifact_location=location)
    except MlflowException:  # created meanwhile by another process
        existing = client.get_experiment_by_name(experiment)
        if existing is None:
            raise
        return existing.experiment_id


def _client(tracking_uri: str):
    """A client on an existing store, with mlflow's fluent API pointed at it too."""
    import mlflow

    database = sqlite_database_path(tracking_uri)
    if not database.is_file():
        raise TrackingStoreError(f"tracking store {database} does not exist: run init_store "
                                 "first (never let logging jobs create it concurrently)")
    check_sqlite_store(database)  # a truncated store: name it and say how to recover
    mlflow.set_tracking_uri(tracking_uri)
    mlflow.set_registry_uri(tracking_uri)
    return mlflow.MlflowClient(tracking_uri=tracking_uri, registry_uri=tracking_uri)


def _experiment_id(client, experiment: str) -> str:
    found = client.get_experiment_by_name(experiment)
    if found is None or found.lifecycle_stage != "active":
        raise TrackingStoreError(f"experiment {experiment!r} is not in the store: run "
                                 "init_store first")
    return found.experiment_id


# --------------------------------------------------------------------------------------------
# Run keys: find, reuse, kill leftovers
# --------------------------------------------------------------------------------------------

def _runs_with_key(client, experiment_id: str, key: str) -> list:
    runs = client.search_runs([experiment_id], filter_string=f"tags.`{RUN_KEY_TAG}` = '{key}'")
    return sorted(runs, key=lambda r: (r.info.start_time or 0, r.info.run_id))


def _previous_run(client, experiment_id: str, key: str):
    """The oldest ``FINISHED`` run of ``key`` (or None), after marking ``RUNNING`` ones ``KILLED``
    (a killed job cannot finish them any more)."""
    finished = None
    for run in _runs_with_key(client, experiment_id, key):
        if run.info.status == "RUNNING":
            client.set_terminated(run.info.run_id, status="KILLED")
        elif run.info.status == "FINISHED" and finished is None:
            finished = run
    return finished


def _keep_one_finished(client, experiment_id: str, key: str, run_id: str) -> str:
    """After finishing ``run_id``: if another finished run of the same key exists (two processes
    raced), delete all but the oldest and return the run id that stays."""
    finished = [r for r in _runs_with_key(client, experiment_id, key) if r.info.status == "FINISHED"]
    if not finished:
        return run_id
    keeper = finished[0].info.run_id
    for run in finished[1:]:
        client.delete_run(run.info.run_id)
    return keeper


def kernel_tags() -> dict[str, str]:
    """``safeinit.kernels``: ``portable`` (the pinned kernels of :mod:`safeinit.core.portable`, the
    same bits on every machine) or ``native`` (``SAFEINIT_NATIVE_KERNELS=1``: this CPU's own
    kernels, results may differ from another machine's), so the two are never mistaken."""
    return {KERNELS_TAG: "portable" if kernels_pinned() else "native"}


def provenance_tags(commit: str, digest: str, source: str) -> dict[str, str]:
    return {"safeinit.git_commit": commit, "safeinit.config_sha256": digest,
            "mlflow.source.git.commit": commit, "mlflow.source.name": source,
            "mlflow.source.type": "LOCAL"}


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


def _log_table(rows, artifact_file: str) -> None:
    """Log a per-cell table (DataFrame or list of dicts) with ``mlflow.log_table``."""
    import mlflow
    import pandas as pd

    frame = rows if isinstance(rows, pd.DataFrame) else pd.DataFrame(list(rows))
    mlflow.log_table(frame, artifact_file=artifact_file)


def _log_artifacts(client, run_id: str, artifacts: Mapping[str, Iterable]) -> None:
    """``{artifact folder: [files]}`` -> the run's artifacts."""
    for folder, paths in dict(artifacts).items():
        for path in paths:
            client.log_artifact(run_id, str(path), artifact_path=folder or None)


# --------------------------------------------------------------------------------------------
# The pickle-free model flavour
# --------------------------------------------------------------------------------------------

def _pinned(*distributions: str) -> list[str]:
    return [f"{name}=={metadata.version(name).split('+')[0]}" for name in distributions]


class SafeinitPyfunc:
    """What ``mlflow.pyfunc.load_model`` returns for a safeinit model (via ``_load_pyfunc``):
    ``predict(X)`` gives the success probability ``p[n]`` (float64) of feature rows ``X[n, d]``
    (a DataFrame with the signature's feature columns, or an array in that order)."""

    def __init__(self, model):
        self.model = model

    def predict(self, model_input, params=None) -> np.ndarray:  # noqa: ARG002 - pyfunc API
        values = model_input.to_numpy() if hasattr(model_input, "to_numpy") else model_input
        return self.model.predict_proba(np.asarray(values, dtype=float))[:, 1]


def _size_and_time_params(run) -> dict[str, Any]:
    """``train_time_s`` (s, as the training job measured it) and ``data.<key>`` (sizes)."""
    out = {f"data.{k}": v for k, v in flatten(run.dataset_info).items() if _is_number(v)}
    if _is_number(run.metrics.get("train_time_s")):
        out["train_time_s"] = f"{float(run.metrics['train_time_s']):.3f}"
    return out


@contextmanager
def _code_snapshot():
    """A temporary copy of the safeinit package (source and package data, no caches), the code
    path of a logged model: ``mlflow.pyfunc.load_model`` puts it on ``sys.path`` before it
    imports the loader module."""
    import shutil
    import tempfile

    package = Path(__file__).resolve().parent
    with tempfile.TemporaryDirectory(prefix="safeinit-code-") as folder:
        target = Path(folder) / package.name
        shutil.copytree(package, target, ignore=shutil.ignore_patterns(
            "__pycache__", "*.pyc", "*.so", "*.nbi", "*.nbc"))
        yield str(target)


def _load_pyfunc(data_path: str) -> SafeinitPyfunc:
    """pyfunc loader (``loader_module: safeinit.tracking``): the weights file through
    ``models.load_model`` (``torch.load(weights_only=True)`` / skops allow-list)."""
    return SafeinitPyfunc(load_model(data_path))


def _signature(feature_names: list[str]):
    from mlflow.models import ModelSignature
    from mlflow.types import ColSpec, Schema

    return ModelSignature(inputs=Schema([ColSpec("double", name) for name in feature_names]),
                          outputs=Schema([ColSpec("double", "p_success")]))


def _check_model_file(model_file: Path, feature_names: list[str] | None) -> None:
    """The file must load with the safe loader and expect exactly these features (``None``: a
    model of any N, ``set_net_any``, whose width follows the scene)."""
    model = load_model(model_file)
    if feature_names is None:
        if getattr(model, "n_vehicles_", 0) is not None:
            raise ValueError(f"model file {model_file}: no feature names given, but it is not a "
                             "model of any N")
        return
    if int(model.n_features_in_) != len(feature_names):
        raise ValueError(f"model file {model_file} expects {model.n_features_in_} features, the "
                         f"signature names {len(feature_names)}")


def _version_with_checksum(client, name: str, sha: str):
    """Versions of ``name`` tagged with model checksum ``sha``, lowest first."""
    from mlflow.exceptions import MlflowException

    try:
        versions = client.search_model_versions(f"name = '{name}'")
    except MlflowException:
        return []
    return sorted((v for v in versions if v.tags.get(MODEL_SHA_TAG) == sha),
                  key=lambda v: int(v.version))


def _register_once(client, name: str, model_uri: str, sha: str, run_name: str,
                   description: str, model_tags: Mapping[str, Any],
                   version_tags: Mapping[str, Any] = ()):
    """The version of ``name`` whose model file has checksum ``sha``; registered only if none
    exists. Returns ``(version: int, newly_registered: bool)``."""
    import mlflow

    found = _version_with_checksum(client, name, sha)
    if found:
        return int(found[0].version), False
    tags = {**{k: str(v) for k, v in dict(version_tags).items()}, MODEL_SHA_TAG: sha,
            "safeinit.run_name": run_name}
    mlflow.register_model(model_uri, name, tags=tags)
    client.update_registered_model(name, description=description)
    for key, value in dict(model_tags).items():
        client.set_registered_model_tag(name, key, str(value))
    found = _version_with_checksum(client, name, sha)
    for duplicate in found[1:]:  # two processes registered the same file at once
        client.delete_model_version(name, duplicate.version)
    return int(found[0].version), True


# --------------------------------------------------------------------------------------------
# Training runs and registered models
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TrainingRunRecord:
    """What one training run of :func:`log_training_run` records.

    run_name: the run's name in the UI. key: ``run_key(...)`` of the job. params: nested config
    dicts, flattened (``training.mlp.epochs``). history: per-epoch records, logged as step
    metrics. metrics: e.g. ``{"val": classification_metrics, "train_time_s": s}`` (flattened,
    step 0). dataset_info: numeric entries become metrics ``dataset.<key>``, the others params.
    model_file: the ``.pt`` / ``.skops`` of ``models.save_model`` (path); feature_names: the
    names of the features it expects, in order (None: a model of any N, logged without a
    signature). artifacts: ``{folder: [files]}`` (figures,
    metrics JSON). tags: extra run tags (e.g. :func:`provenance_tags`). dataset: the training
    data as an MLflow dataset input (:class:`DatasetRecord`: name, source, digest; not the data
    itself). input_example: a few feature rows ``[k, d]`` saved with the logged model.

    Besides, ``metrics["train_time_s"]`` (s, measured by the training job) and the numeric
    ``dataset_info`` entries are logged as params ``train_time_s`` and ``data.<key>`` too, so
    that the runs table can show them as columns next to the config params.
    """

    run_name: str
    key: str
    params: Mapping[str, Any]
    history: Iterable[Mapping[str, Any]]
    metrics: Mapping[str, Any]
    dataset_info: Mapping[str, Any]
    model_file: Any
    feature_names: list[str] | None
    artifacts: Mapping[str, Iterable] | None = None
    tags: Mapping[str, Any] | None = None
    dataset: DatasetRecord | None = None
    input_example: Any = None


@dataclass(frozen=True)
class DatasetRecord:
    """A training data set as an MLflow dataset input: ``name`` (e.g. ``runs v6_r4 N4``),
    ``source`` (the folder or files it was read from), ``digest`` (SHA-256 of its files, hex;
    MLflow shows its first characters), ``rows`` (number of records) and ``context``
    (``training``). Only this description is logged, never the data."""

    name: str
    source: str
    digest: str
    rows: int
    context: str = "training"


def files_digest(paths: Iterable) -> str:
    """SHA-256 over the names and SHA-256 of ``paths`` (in the given order), hex."""
    record = [[Path(p).name, file_sha256(p)] for p in paths]
    return hashlib.sha256(json.dumps(record, separators=(",", ":")).encode()).hexdigest()


def _log_dataset(dataset: DatasetRecord) -> None:
    import mlflow
    from mlflow.data.artifact_dataset_sources import _create_dataset_source_for_artifact_repo
    from mlflow.data.meta_dataset import MetaDataset

    # MetaDataset: source, name and digest only; the UI shows it under the run's datasets. The
    # local-file source class is made at run time by mlflow (resolving a path by guessing
    # warns: it matches two registered classes), so it is built directly here.
    local_source = _create_dataset_source_for_artifact_repo("file", "LocalArtifactDatasetSource")
    source = local_source(Path(dataset.source).resolve().as_uri())
    meta = MetaDataset(source=source, name=dataset.name, digest=dataset.digest[:20])
    mlflow.log_input(meta, context=dataset.context,
                     tags={"sha256": dataset.digest, "rows": str(int(dataset.rows))})



def log_training_run(tracking_uri: str, experiment: str, run: TrainingRunRecord,
                     registered_name: str, *, description: str = "",
                     model_tags: Mapping[str, Any] | None = None,
                     version_tags: Mapping[str, Any] | None = None,
                     alias: str = DEFAULT_ALIAS) -> dict:
    """Record one training job and register its model file, at most once per ``run.key``.

    run: what the run records (:class:`TrainingRunRecord`). A ``FINISHED`` run with its key is
    returned as it is (``"reused": True``), ``RUNNING`` leftovers become ``KILLED``.
    ``run.model_file`` must load with ``models.load_model`` and expect
    ``len(run.feature_names)`` features. It is logged under ``model_file/`` and as the model
    ``registered_name`` (pyfunc over the file, signature with the feature names), then
    registered as a version of ``registered_name`` unless a version with the same file checksum
    exists. description / model_tags: of the registered model. ``alias`` then points at the
    highest version of that name. version_tags: tags of the version registered here (setting, N,
    git commit, ...), besides ``safeinit.model_sha256``.

    The logged model declares its ``requirements.txt`` (pinned: mlflow, the libraries of its file
    and of the loader) and ships the safeinit package as its code path, so that
    ``mlflow.pyfunc.load_model`` loads it in an environment with only those requirements.

    Returns ``{"run_id", "experiment_id", "registered_name", "model_version" (int), "model_uri",
    "model_sha256", "reused"}``.
    """
    import mlflow

    run_name, key, feature_names = run.run_name, run.key, run.feature_names
    model_file = Path(run.model_file)
    if model_file.suffix not in _REQUIREMENTS:
        raise ValueError(f"model file {model_file}: expected a .pt or .skops file")
    feature_names = None if feature_names is None else list(feature_names)
    _check_model_file(model_file, feature_names)
    client = _client(tracking_uri)
    experiment_id = _experiment_id(client, experiment)
    sha = file_sha256(model_file)
    result = {"experiment_id": experiment_id, "registered_name": registered_name,
              "model_sha256": sha}
    previous = _previous_run(client, experiment_id, key)
    if previous is not None:
        version = _version_with_checksum(client, registered_name, sha)
        if version:
            return {**result, "run_id": previous.info.run_id, "reused": True,
                    "model_version": int(version[0].version),
                    "model_uri": f"models:/{registered_name}/{version[0].version}"}
        client.delete_run(previous.info.run_id)  # its version was deleted: log it again
    dataset = flatten(run.dataset_info, "dataset")
    all_tags = {"safeinit.stage": "training", RUN_KEY_TAG: key, **kernel_tags(),
                **dict(run.tags or {})}
    with mlflow.start_run(experiment_id=experiment_id, run_name=run_name,
                          tags={k: str(v) for k, v in all_tags.items()}) as active:
        run_id = active.info.run_id
        _log_batched(
            client, run_id,
            params={**flatten(run.params),
                    **{k: v for k, v in dataset.items() if not _is_number(v)},
                    **_size_and_time_params(run)},
            metrics=_history_metrics(run.history)
            + [_metric(k, v) for k, v in flatten(run.metrics).items() if _is_number(v)]
            + [_metric(k, v) for k, v in dataset.items() if _is_number(v)])
        _log_artifacts(client, run_id, {MODEL_FILE_ARTIFACT_DIR: [model_file],
                                        **dict(run.artifacts or {})})
        if run.dataset is not None:
            _log_dataset(run.dataset)
        example = None
        if run.input_example is not None:
            import pandas as pd

            example = pd.DataFrame(np.asarray(run.input_example, dtype=float),
                                   columns=list(feature_names))
        with _code_snapshot() as code:
            info = mlflow.pyfunc.log_model(
                name=registered_name, loader_module=LOADER_MODULE, data_path=str(model_file),
                signature=None if feature_names is None else _signature(feature_names),
                input_example=example,
                code_paths=[code], pip_requirements=_pinned(*_REQUIREMENTS[model_file.suffix]))
        version, _ = _register_once(client, registered_name, info.model_uri, sha, run_name,
                                    description, model_tags or {}, version_tags or {})
        _point_alias_at_highest_version(client, registered_name, alias)
        client.set_tag(run_id, "safeinit.model_version", str(version))
        client.set_tag(run_id, "safeinit.model_uri", f"models:/{registered_name}/{version}")
    run_id = _keep_one_finished(client, experiment_id, key, run_id)
    return {**result, "run_id": run_id, "reused": False, "model_version": version,
            "model_uri": f"models:/{registered_name}/{version}"}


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
    kind: str  # "mlp", "logistic", "gbm", "hgb" or "set_net" (models.loaded_kind)
    model: Any  # the safeinit model object of ``models.load_model``

    def predict_proba(self, X) -> np.ndarray:
        """``[n, 2]`` float64 ``(1 - p, p)`` exactly as the saved model file predicts."""
        return self.model.predict_proba(X)


def load_registered_model(tracking_uri: str, name: str, alias: str = DEFAULT_ALIAS,
                          version: int | None = None, load=load_model) -> RegisteredModel:
    """Load version ``version`` of registered model ``name``, or (``version=None``) the version
    that ``alias`` points at, without unpickling anything.

    Raises ``UnsafeModelError`` (naming the model and version) if the version is not a safeinit
    weights file behind ``loader_module: safeinit.tracking`` (for example a model that an older
    safeinit logged with mlflow's pickle-based ``pytorch`` flavour: rebuild such a store), or if
    the file's SHA-256 differs from the one recorded at registration. ``load`` reads the
    verified weights file (``models.load_scoring_model``: for scoring only).
    """
    import mlflow
    from mlflow.models import Model


    client = _client(tracking_uri)
    if version is None:
        found = client.get_model_version_by_alias(name, alias)
    else:
        found = client.get_model_version(name, str(int(version)))
    label = f"registered model {name!r} version {found.version}"
    local = Path(mlflow.artifacts.download_artifacts(artifact_uri=f"models:/{name}/{found.version}"))
    mlmodel = Model.load(str(local / "MLmodel"))  # YAML, no code
    weights = _verified_weights(local, dict(mlmodel.flavors), found.tags.get(MODEL_SHA_TAG), label)
    model = load(weights)
    return RegisteredModel(name=name, version=int(found.version), run_id=found.run_id,
                           kind=loaded_kind(model), model=model)


def _verified_weights(local: Path, flavors: Mapping[str, Any], expected: str | None,
                      label: str) -> Path:
    """The weights file of a registered model's folder ``local`` (its ``MLmodel`` flavours
    ``flavors``), or ``UnsafeModelError``: not a safeinit weights file behind ``loader_module:
    safeinit.tracking``, or a file whose SHA-256 is not ``expected`` (the registration's)."""
    pyfunc = flavors.get("python_function", {})
    data = pyfunc.get("data")
    if set(flavors) != {"python_function"} or pyfunc.get("loader_module") != LOADER_MODULE \
            or not data or Path(data).suffix not in _REQUIREMENTS:
        raise UnsafeModelError(
            f"{label} is not a safeinit weights file (flavours {sorted(flavors)}, loader "
            f"{pyfunc.get('loader_module')!r}): loading it could unpickle arbitrary code, so it is "
            "refused. A store written by an older safeinit holds pickled models: delete the store "
            "and its marker (mlflow/store.json) and rerun the pipeline")
    weights = local / data
    if weights.is_dir():
        files = [p for p in weights.iterdir() if p.suffix in _REQUIREMENTS]
        weights = files[0] if len(files) == 1 else weights
    if not weights.is_file() or expected is None or file_sha256(weights) != expected:
        raise UnsafeModelError(f"{label}: its weights file {weights} is missing or differs from "
                               f"the one registered (SHA-256 {expected}); refused")
    return weights


@dataclass
class RegisteredFiles:
    """Where a registered model version's files lie, read from the store's database:
    ``weights`` (verified like :func:`load_registered_model`), the training run's artifact
    folder ``run_artifacts``, the registered model's tags and the run's parameters."""

    name: str
    version: int
    run_id: str
    weights: Path
    run_artifacts: Path
    model_tags: dict
    run_params: dict


class NotReadableDirectly(LookupError):
    """The store cannot be read without MLflow (not a local sqlite store of this schema, or
    busy); the caller goes through MLflow instead."""


def _local_folder(uri: str) -> Path:
    parsed = urlparse(uri)
    if parsed.scheme not in ("file", "") or parsed.netloc not in ("", "localhost"):
        raise NotReadableDirectly(f"artifacts at {uri} are not local files")
    return Path(unquote(parsed.path))


def registered_files(tracking_uri: str, name: str, alias: str = DEFAULT_ALIAS,
                     version: int | None = None) -> RegisteredFiles:
    """The files of version ``version`` of registered model ``name`` (or the version ``alias``
    points at), read from the sqlite database read-only with the standard library: no MLflow
    import (seconds) for an online call. ``LookupError`` naming what is missing (the registered
    names in the message); ``UnsafeModelError`` as :func:`load_registered_model`;
    :class:`NotReadableDirectly` where only MLflow can read the store."""
    try:
        database = sqlite_database_path(tracking_uri).resolve()
    except ValueError as error:
        raise NotReadableDirectly(str(error)) from None
    if not database.is_file():
        raise NotReadableDirectly(f"{database}: no such store")
    try:
        with contextlib.closing(sqlite3.connect(f"{database.as_uri()}?mode=ro", uri=True,
                                                timeout=1.0)) as db:
            def rows(query, *args):
                return db.execute(query, args).fetchall()

            known = [r[0] for r in rows("SELECT name FROM registered_models ORDER BY name")]
            label = f"registered model {name!r} " + (f"version {version}" if version is not None
                                                     else f"alias {alias!r}")
            missing = LookupError(f"{label} not found in {tracking_uri}"
                                  + (f" (registered: {', '.join(known)})" if known else ""))
            if version is None:
                found = rows("SELECT version FROM registered_model_aliases WHERE name = ? AND "
                             "alias = ?", name, alias)
                if not found:
                    raise missing
                version = int(found[0][0])
            found = rows("SELECT run_id, storage_location, status FROM model_versions WHERE "
                         "name = ? AND version = ?", name, int(version))
            if not found or found[0][2] != "READY":
                raise missing
            run_id, storage, _ = found[0]
            sha = rows("SELECT value FROM model_version_tags WHERE name = ? AND version = ? AND "
                       "key = ?", name, int(version), MODEL_SHA_TAG)
            artifacts = rows("SELECT artifact_uri FROM runs WHERE run_uuid = ?", run_id)
            model_tags = dict(rows("SELECT key, value FROM registered_model_tags WHERE name = ?",
                                   name))
            run_params = dict(rows("SELECT key, value FROM params WHERE run_uuid = ?", run_id))
    except sqlite3.Error as error:  # busy, a hot journal, another schema: MLflow reads it
        raise NotReadableDirectly(f"{database}: {error}") from None
    if not artifacts or not storage:
        raise NotReadableDirectly(f"{label}: no artifact locations recorded")
    local = _local_folder(storage)
    label = f"registered model {name!r} version {version}"
    try:
        flavors = dict(yaml.safe_load((local / "MLmodel").read_text(encoding="utf-8"))["flavors"])
    except (OSError, yaml.YAMLError, KeyError, TypeError) as error:
        raise UnsafeModelError(f"{label}: its MLmodel file cannot be read "
                               f"({type(error).__name__}); refused") from None
    weights = _verified_weights(local, flavors, sha[0][0] if sha else None, label)
    return RegisteredFiles(name=name, version=int(version), run_id=run_id, weights=weights,
                           run_artifacts=_local_folder(artifacts[0][0]), model_tags=model_tags,
                           run_params=run_params)


def model_description(kind: str, setting: str, setting_values: Mapping[str, Any], n: int,
                      feature_names: list[str], heading_encoding: str,
                      dataset: Mapping[str, Any]) -> str:
    """The registered model's description: setting, N, features and data size."""
    names = list(feature_names)
    shown = ", ".join(names[:6]) + (", ..., " + names[-1] if len(names) > 6 else "")
    return (f"safeinit {kind} classifier of run success for setting {setting} (speed "
            f"{setting_values['speed']} m/s, danger radius {setting_values['danger_radius']} m), "
            f"N = {n} vehicles. Input: {len(names)} features ({shown}; heading encoding "
            f"{heading_encoding}, vehicles in counter-clockwise order), output p_success. Trained "
            f"on {dataset.get('train_size', '?')} of {dataset.get('size', '?')} simulated runs "
            f"(success rate {float(dataset.get('success_rate', math.nan)):.3f}), validated on "
            f"{dataset.get('validation_size', '?')}. Stored as its safe weights file; load with "
            "safeinit.tracking.load_registered_model (no pickle).")


# --------------------------------------------------------------------------------------------
# Evaluation runs
# --------------------------------------------------------------------------------------------

CELL_IDENTITY_KEYS = ("setting", "n_vehicles", "n_fixed")
#: the strategies of an evaluation cell (``<strategy>_p_s``, ``<strategy>_n_success``, ...)
STRATEGIES = ("learned", "random", "expected_random", "oracle")
#: step metrics of an evaluation run, ``by_N_fixed.<metric>`` with step = N_fixed
EVALUATION_SERIES = ("learned_p_s", "random_p_s", "oracle_p_s", "gap_closed")


def evaluation_summary(cells: Iterable[Mapping[str, Any]]) -> tuple[dict, dict, list[dict]]:
    """``(metrics, series, rows)`` of the evaluation cells of one (setting, N).

    metrics: pooled over the cells (every cell has its own runs): per strategy (learned, random,
    expected_random, oracle) ``<s>_p_s`` (%, 100 x summed successes / summed runs),
    ``<s>_n_success`` and ``<s>_timeout_runs`` (sums), ``<s>_violations_per_run`` and
    ``<s>_N_col`` (run-weighted means); ``gap_closed`` (the mean over the cells of the share of
    the random-to-oracle gap the learned choice closes, as the selectors table pools it; cells
    without a gap are skipped), ``diff_p_s`` (learned - random, points),
    ``mcnemar_b`` / ``mcnemar_c`` / ``same_choice_runs`` / ``n_runs`` (sums) and ``n_cells``:
    at most 30 metrics whatever the number of cells. series: ``{"by_N_fixed.<m>": {N_fixed:
    value}}`` for :data:`EVALUATION_SERIES`, which the chart view draws against N_fixed. rows:
    the cells' numeric entries, one dict per cell in N_fixed order (the per-cell table)."""
    cells = sorted((dict(c) for c in cells), key=lambda c: int(c["n_fixed"]))
    if not cells:
        raise ValueError("no evaluation cells to summarise")
    runs = np.array([float(c.get("n_runs", math.nan)) for c in cells])
    total_runs = float(runs.sum())
    metrics: dict[str, float] = {"n_cells": float(len(cells)), "n_runs": total_runs}

    def column(key):
        values = [c.get(key) for c in cells]
        return np.array(values, dtype=float) if all(_is_number(v) for v in values) else None

    for strategy in STRATEGIES:
        for total in ("n_success", "timeout_runs"):
            values = column(f"{strategy}_{total}")
            if values is not None:
                metrics[f"{strategy}_{total}"] = float(values.sum())
        if f"{strategy}_n_success" in metrics and total_runs > 0:
            metrics[f"{strategy}_p_s"] = 100.0 * metrics[f"{strategy}_n_success"] / total_runs
        for mean in ("violations_per_run", "N_col"):
            values = column(f"{strategy}_{mean}")
            if values is not None and total_runs > 0:
                metrics[f"{strategy}_{mean}"] = float((values * runs).sum() / total_runs)
    gaps = column("gap_closed")
    if gaps is not None and np.isfinite(gaps).any():
        metrics["gap_closed"] = float(np.nanmean(gaps))  # as the selectors table pools it
    if {"learned_p_s", "random_p_s"} <= set(metrics):
        metrics["diff_p_s"] = metrics["learned_p_s"] - metrics["random_p_s"]
    for total in ("mcnemar_b", "mcnemar_c", "same_choice_runs"):
        values = column(total)
        if values is not None:
            metrics[total] = float(values.sum())
    series = {f"by_N_fixed.{key}": {int(c["n_fixed"]): float(c[key]) for c in cells
                                    if _is_number(c.get(key))} for key in EVALUATION_SERIES}
    rows = [{k: v for k, v in c.items() if _is_number(v) or k in CELL_IDENTITY_KEYS}
            for c in cells]
    return metrics, {k: v for k, v in series.items() if v}, rows


@dataclass(frozen=True)
class EvaluationRunRecord:
    """What one evaluation run of :func:`log_evaluation_run` records.

    run_name: the run's name in the UI. key: ``run_key(...)`` of the job. metrics: nested dict,
    flattened to keys such as ``fixed2.learned_p_s``; non-numeric and infinite entries are
    skipped, NaN is kept. params: nested dict, flattened, logged as params. artifacts:
    ``{folder: [files]}`` (tables, figures). series: ``{metric: {step: value}}`` (or a list:
    steps 0, 1, ...), logged as step metrics (non-finite values skipped), e.g. p_s against N,
    which the UI's chart view draws as a line. tags: extra run tags. tables: ``{name: rows}``
    (a list of dicts or a DataFrame), logged with ``mlflow.log_table`` as ``tables/<name>.json``
    (the per-cell detail, viewable in the UI's artifact and evaluation views).
    """

    run_name: str
    key: str
    metrics: Mapping[str, Any]
    params: Mapping[str, Any] | None = None
    artifacts: Mapping[str, Iterable] | None = None
    series: Mapping[str, Any] | None = None
    tags: Mapping[str, Any] | None = None
    tables: Mapping[str, Any] | None = None


def log_evaluation_run(tracking_uri: str, experiment: str, run: EvaluationRunRecord, *,
                       model_name: str | None = None, model_version: int | None = None) -> dict:
    """Record one evaluation job, at most once per ``run.key`` (see ``log_training_run``).

    run: what the run records (:class:`EvaluationRunRecord`). model_name / model_version: the
    registered model that chose the candidates, recorded as tags ``safeinit.model_name``,
    ``safeinit.model_version`` and param ``model_uri``.
    Returns ``{"run_id", "experiment_id", "reused"}``.
    """
    import mlflow

    key, metrics, series = run.key, run.metrics, run.series
    client = _client(tracking_uri)
    experiment_id = _experiment_id(client, experiment)
    previous = _previous_run(client, experiment_id, key)
    if previous is not None:
        return {"run_id": previous.info.run_id, "experiment_id": experiment_id, "reused": True}
    all_params = flatten(run.params or {})
    all_tags = {"safeinit.stage": "evaluation", RUN_KEY_TAG: key, **kernel_tags(),
                **dict(run.tags or {})}
    if model_name is not None:
        all_tags["safeinit.model_name"] = model_name
        if model_version is not None:
            all_tags["safeinit.model_version"] = int(model_version)
            all_params["model_uri"] = f"models:/{model_name}/{int(model_version)}"
    cell_metrics = [_metric(k, v) for k, v in flatten(metrics).items()
                    if _is_number(v) and not math.isinf(float(v))]
    stamp = int(time.time() * 1000)
    for name, values in dict(series or {}).items():
        steps = values.items() if isinstance(values, Mapping) else enumerate(values)
        cell_metrics += [_metric(name, v, step, stamp) for step, v in steps
                         if _is_number(v) and math.isfinite(float(v))]
    with mlflow.start_run(experiment_id=experiment_id, run_name=run.run_name,
                          tags={k: str(v) for k, v in all_tags.items()}) as active:
        _log_batched(client, active.info.run_id, params=all_params, metrics=cell_metrics)
        _log_artifacts(client, active.info.run_id, run.artifacts or {})
        for name, rows in dict(run.tables or {}).items():
            _log_table(rows, f"tables/{name}.json")
    run_id = _keep_one_finished(client, experiment_id, key, active.info.run_id)
    return {"run_id": run_id, "experiment_id": experiment_id, "reused": False}


# --------------------------------------------------------------------------------------------
# Selectors: one evaluation run per (setting, selector)
# --------------------------------------------------------------------------------------------

#: the metrics every selector's evaluation run carries, pooled over the setting's cells, so that
#: the UI's compare view lines the selectors up
SELECTOR_METRICS = ("p_s", "p_s_low", "p_s_high", "violations_per_run", "gap_closed",
                    "expected_random_p_s", "oracle_p_s", "mcnemar_b", "mcnemar_c", "mcnemar_p",
                    "online_time_ms")
#: step metrics of a selector's run, ``by_N.<metric>`` with step = N (pooled over the cells of
#: that N), which the chart view draws against N: one line per selector
SELECTOR_SERIES = ("p_s", "gap_closed", "violations_per_run")


def selector_evaluation_metrics(table, timing, selector: str) -> tuple[dict, dict, Any]:
    """``(metrics, series, cells)`` of one selector from ``tables/<setting>_selectors.csv``
    (``table``, a DataFrame) and its online timing CSV (``timing``).

    ``metrics``: the pooled row's :data:`SELECTOR_METRICS` (``gap_closed`` the mean over the cells,
    McNemar against ``paper_mlp`` on the summed discordant counts; ``online_time_ms`` the mean
    online time per cell, ms: measured for learned selectors, estimated for ``rollout`` and
    ``hybrid_k``); entries missing from the table (no ``paper_mlp``, so no McNemar) are left out.
    ``series``: ``{"by_N.<metric>": {N: value}}`` for :data:`SELECTOR_SERIES`, pooled over the
    cells of each N (``p_s``: 100 x summed successes / summed runs; ``gap_closed``: mean over the
    cells, as in the pooled row; ``violations_per_run``: run-weighted mean). ``cells``: the
    selector's per-cell rows (a DataFrame in (N, N_fixed) order with ``online_time_ms``), the
    per-cell detail that the run logs as a table instead of one metric per cell."""
    mine = table[table["selector"] == selector]
    if mine.empty:
        raise ValueError(f"selector {selector!r} has no rows in the selectors table")
    pooled = mine[mine["n_vehicles"].astype(str) == "all"]
    cells = mine[mine["n_vehicles"].astype(str) != "all"].copy()
    cells["n_vehicles"] = cells["n_vehicles"].astype(int)
    cells["n_fixed"] = cells["n_fixed"].astype(int)
    cells = cells.sort_values(["n_vehicles", "n_fixed"]).reset_index(drop=True)
    times = timing[timing["selector"] == selector]
    times = {(int(r.n_vehicles), int(r.n_fixed)): 1000.0 * float(r.online_time_s)
             for r in times.itertuples()}
    cells["online_time_ms"] = [times.get((n, f), math.nan)
                               for n, f in zip(cells["n_vehicles"], cells["n_fixed"])]
    metrics = {}
    if len(pooled):
        row = pooled.iloc[0]
        metrics = {k: float(row[k]) for k in SELECTOR_METRICS
                   if k in row.index and _is_number(row[k]) and not _is_missing(row[k])}
        if times:
            metrics["online_time_ms"] = float(np.mean(list(times.values())))
    series = {f"by_N.{k}": {} for k in SELECTOR_SERIES}
    for n, group in cells.groupby("n_vehicles"):
        runs = group["n_runs"].astype(float)
        series["by_N.p_s"][int(n)] = float(100.0 * group["n_success"].astype(float).sum()
                                           / runs.sum())
        series["by_N.gap_closed"][int(n)] = float(group["gap_closed"].astype(float).mean())
        series["by_N.violations_per_run"][int(n)] = float(
            (group["violations_per_run"].astype(float) * runs).sum() / runs.sum())
    return metrics, series, cells


def _is_missing(value) -> bool:
    try:
        return bool(np.isnan(value))
    except TypeError:
        return value is None
