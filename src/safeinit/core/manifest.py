"""The manifest of an output folder: every file a pipeline job wrote, its kind, SHA-256 and rule.

Each finished job leaves one small file, ``<output_dir>/.manifest/<rule>/<wildcards>.json``
(checksummed JSON, written atomically after the job's outputs, so parallel jobs never share a
file and a job killed before it is done leaves the previous record or none). It holds:

- ``rule`` and ``wildcards``: the job;
- ``outputs``: ``[{path, kind, sha256, bytes}]`` of every declared output under the output
  folder (``path`` relative to it, ``kind`` from :func:`artefact_kind`);
- ``inputs``: the paths (relative to the output folder) of the job's inputs inside it, so that
  the files downstream of a damaged one are known without Snakemake (:func:`downstream_jobs`);
- ``store``: for the jobs that write the MLflow store (its SQLite database and artifacts folder
  change each time a run is logged, so they carry no checksum): the database and artifacts paths
  relative to the output folder, or null when the store lies outside it.

The manifest is not a declared output: Snakemake's plan never depends on it.
``safeinit.pipeline.verify`` reads it to check and repair the folder.
"""

import hashlib
import os
import re
from dataclasses import dataclass
from pathlib import Path

from safeinit.core.io import read_json, write_json_atomic

MANIFEST_DIR = ".manifest"
_HASH_CHUNK_BYTES = 1 << 20

#: (pattern on the path relative to the output folder, kind); the first match wins
ARTEFACT_KINDS = (
    (r"(^|/)mlflow/store\.json$", "store_marker"),
    (r"\.mlflow\.json$|(^|/)mlflow\.json$", "tracking_record"),
    (r"(^|/)value_grids/[^/]+\.npz$", "grid"),
    (r"(^|/)(curve_)?data/.+\.parquet$", "shard"),
    (r"(^|/)(curve_)?scenes/.+\.npz$", "scene_shard"),
    (r"(^|/)models/.+\.(pt|skops)$", "model"),
    (r"(^|/)selectors/.+\.json$", "selector_report"),
    (r"(^|/)selectors/.+", "selector"),
    (r"(^|/)models/.+\.json$", "model_report"),
    (r"(^|/)(evaluation|cells)/.+", "evaluation_cell"),
    (r"^protocol_study/.+\.csv$", "study_part"),
    (r"^tables/.+\.csv$", "table"),
    (r"\.png$", "figure"),
    (r"\.html$", "report"),
    (r"\.json$", "metrics"),
)


def artefact_kind(relative_path):
    """The kind of the pipeline file at ``relative_path`` (relative to the output folder):
    ``grid``, ``shard``, ``scene_shard``, ``model``, ``selector``, ``evaluation_cell``,
    ``study_part``, ``table``, ``figure``, ``metrics``, ... (:data:`ARTEFACT_KINDS`), else
    ``file``."""
    text = Path(relative_path).as_posix()
    for pattern, kind in ARTEFACT_KINDS:
        if re.search(pattern, text):
            return kind
    return "file"


def file_sha256(path):
    """Hex SHA-256 of the bytes of the file ``path`` (read in 1 MiB chunks)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(_HASH_CHUNK_BYTES), b""):
            digest.update(chunk)
    return digest.hexdigest()


def _inside(path, output_dir):
    """``path`` relative to ``output_dir`` (POSIX text), or None when it lies outside."""
    relative = os.path.relpath(os.path.abspath(path), os.path.abspath(output_dir))
    if relative == os.curdir or relative.split(os.sep)[0] == os.pardir:
        return None
    return Path(relative).as_posix()


def _job_key(wildcards):
    """The file name of a job's record: its wildcards ``name=value`` joined by ``,`` (``_``
    without wildcards)."""
    items = sorted(dict(wildcards).items())
    key = ",".join(f"{name}={value}" for name, value in items) or "_"
    return re.sub(r"[^A-Za-z0-9_.,=-]", "_", key)


def job_manifest_path(output_dir, rule, wildcards):
    return Path(output_dir) / MANIFEST_DIR / rule / f"{_job_key(wildcards)}.json"


def store_paths(tracking_uri):
    """``(database, artifacts folder)`` of a ``sqlite:///PATH`` tracking URI (the store's layout,
    ``safeinit.tracking``: artifacts beside the database)."""
    prefix = "sqlite:///"
    if not str(tracking_uri).startswith(prefix):
        raise ValueError(f"expected a sqlite:///PATH tracking URI, got {tracking_uri!r}")
    database = Path(str(tracking_uri)[len(prefix):])
    return database, database.parent / "artifacts"


def write_job_manifest(output_dir, rule, wildcards, inputs, outputs, tracking_uri=None):
    """Record a finished job (see the module docstring); return the record's path.

    ``inputs`` and ``outputs``: file paths as the job saw them (relative to the working folder or
    absolute); those outside ``output_dir`` are left out. ``tracking_uri``: the MLflow store the
    job wrote, if any. Cost: one read of every output (SHA-256).
    """
    entries = []
    for path in outputs:
        relative = _inside(path, output_dir)
        if relative is None or not os.path.isfile(path):
            continue
        entries.append({"path": relative, "kind": artefact_kind(relative),
                        "sha256": file_sha256(path), "bytes": os.path.getsize(path)})
    record = {"rule": rule, "wildcards": {k: str(v) for k, v in dict(wildcards).items()},
              "inputs": sorted({r for r in (_inside(p, output_dir) for p in inputs) if r}),
              "outputs": entries, "store": None}
    if tracking_uri is not None:
        database, artifacts = store_paths(tracking_uri)
        database_in, artifacts_in = _inside(database, output_dir), _inside(artifacts, output_dir)
        if database_in is not None:
            record["store"] = {"database": database_in, "artifacts": artifacts_in}
    target = job_manifest_path(output_dir, rule, wildcards)
    write_json_atomic(target, record)
    return target


@dataclass
class JobRecord:
    """One job of the manifest: its record file, and the record (None when the file is damaged:
    ``error`` says how)."""

    file: Path
    output_dir: Path
    record: dict | None
    error: str | None = None

    @property
    def outputs(self):
        return [entry["path"] for entry in (self.record or {}).get("outputs", [])]

    @property
    def inputs(self):
        return list((self.record or {}).get("inputs", []))


def _salvage(path):
    """The record of a damaged manifest file if it still parses as JSON (its outputs are then
    known, though not their checksums), else None."""
    try:
        record = read_json(path, checked=False)
    except Exception:  # noqa: BLE001 - unreadable: nothing to salvage
        return None
    return record if isinstance(record, dict) and isinstance(record.get("outputs"), list) else None


def read_job_records(output_dir):
    """Every :class:`JobRecord` of the output folder ``output_dir``, in file order."""
    output_dir = Path(output_dir)
    records = []
    for file in sorted((output_dir / MANIFEST_DIR).glob("*/*.json")):
        try:
            records.append(JobRecord(file, output_dir, read_json(file)))
        except Exception as exc:  # noqa: BLE001 - a damaged record is reported, not fatal
            records.append(JobRecord(file, output_dir, _salvage(file), str(exc)))
    return records


#: folders never searched for output folders (environments, version control, caches)
SKIPPED_FOLDERS = {".git", ".snakemake", ".venv", "venv", "node_modules", "__pycache__",
                   ".pytest_cache"}


def find_output_dirs(root):
    """The output folders at or below ``root``: those holding a manifest (``.manifest/``)."""
    found = []
    for folder, subfolders, _ in os.walk(root):
        if MANIFEST_DIR in subfolders:
            found.append(Path(folder))
        subfolders[:] = sorted(d for d in subfolders
                               if d not in SKIPPED_FOLDERS and d != MANIFEST_DIR)
    return sorted(found)


def downstream_jobs(records, damaged_paths):
    """The jobs to rebuild when the files ``damaged_paths`` (relative to the output folder) are
    bad: those that wrote them and, transitively, every job that read an output of a job to
    rebuild. Returns the :class:`JobRecord` list in ``records`` order."""
    consumers = {}
    for job in records:
        for path in job.inputs:
            consumers.setdefault(path, []).append(job)
    writer = {path: job for job in records for path in job.outputs}
    todo = [writer[path] for path in damaged_paths if path in writer]
    chosen = {}
    while todo:
        job = todo.pop()
        if id(job) in chosen:
            continue
        chosen[id(job)] = job
        for path in job.outputs:
            todo += consumers.get(path, [])
    return [job for job in records if id(job) in chosen]
