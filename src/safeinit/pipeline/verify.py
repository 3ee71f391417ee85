"""Check every artefact the pipeline wrote under a folder; list the damaged ones, or repair them.

``python -m safeinit.pipeline.verify FOLDER [--repair]`` (no Snakemake needed). ``FOLDER`` is an
output folder (the config's ``output_dir``) or any folder above one: every output folder below
it that holds a manifest (``.manifest/``, :mod:`safeinit.core.manifest`) is checked. Each job of
the pipeline recorded there what it wrote, so verify checks exactly those files, every kind
(grids, shards, models, selectors, scene shards, evaluation cells, study parts, metrics, tables,
figures), and nothing else:

- every recorded output exists and has the SHA-256 its job recorded (one read of each file);
- the job records themselves are intact (checksummed JSON);
- the MLflow store (its SQLite database changes as runs are logged, so it carries no checksum):
  SQLite's ``PRAGMA quick_check``; a hot journal left by a killed writer (``mlflow.db-journal``)
  is first rolled back by a read-write open, as SQLite's next writer would, and is no damage;
- left-over temporary files of interrupted atomic writes of recorded files
  (``.NAME.XXXX.tmp.SUFFIX``).

It prints one line per damaged file and exits 1 if there is any. With ``--repair`` (``--delete``
is the same) it deletes the damaged files *and everything built from them*: the outputs of every
job that wrote a damaged file and, transitively, of every job that read one of those outputs (the
manifest records each job's inputs), with their job records; for a damaged store its database,
journal, artifacts folder, marker ``store.json`` and the outputs of every job that logged to it.
The next run of the pipeline (``snakemake``) then rebuilds exactly those files, since each of
them is missing; without deleting what lies downstream, Snakemake would say "Nothing to be done".
Nothing outside the manifest is ever deleted.

An output folder without a manifest (written by a safeinit version before it: one with
``value_grids/``, ``data/``, ``models/``, ``evaluation/`` or ``mlflow/``) is checked with the
pipeline's readers, by file name, and never changed; any other folder without one is refused.
"""

import argparse
import os
import re
import shutil
import sys
from pathlib import Path

from safeinit.core.io import DataFileError, read_json, read_npz
from safeinit.core.manifest import (SKIPPED_FOLDERS, downstream_jobs, file_sha256,
                                    find_output_dirs, read_job_records)
from safeinit.tracking import check_sqlite_store, store_files
from safeinit.datasets.run_shards import read_shard
from safeinit.models.kinds import load_model
from safeinit.reach.value_grid import load_value_grid

TEMP_FILE = re.compile(r"^\.(?P<target>.+)\.[A-Za-z0-9_]+\.tmp(\..*)?$")  # see io.atomic_path


def _reason(exc):
    """What is wrong, without the remedy (the command's summary says it once)."""
    return getattr(exc, "reason", None) or str(exc).split("; delete ")[0]


# --------------------------------------------------------------------------------------------
# Output folders with a manifest
# --------------------------------------------------------------------------------------------

def check_store(database):
    """Raise :class:`DataFileError` when the MLflow store's SQLite file ``database`` is missing
    or damaged (after rolling back a hot journal)."""
    database = Path(database)
    if not database.is_file():
        raise DataFileError(f"MLflow store {database}: missing")
    check_sqlite_store(database)  # rolls a hot journal back first (tracking.roll_back_hot_journal)


class _Folder:
    """The manifest of one output folder and what its check found."""

    def __init__(self, output_dir):
        self.root = Path(output_dir)
        self.records = read_job_records(self.root)
        self.damaged = {}  # path relative to root -> reason
        self.damaged_records = []  # JobRecord with a damaged record file
        self.damaged_stores = {}  # database path relative to root -> store entry
        self.leftovers = []  # temporary files (absolute)
        self.checked = 0

    def stores(self):
        found = {}
        for job in self.records:
            store = (job.record or {}).get("store")
            if store:
                found.setdefault(store["database"], store)
        return found

    def check(self):
        outputs = {}
        for job in self.records:
            if job.error is not None:
                self.checked += 1
                self.damaged_records.append(job)
                for path in job.outputs:
                    self.damaged[path] = f"its job record {job.file} is damaged"
                continue
            for entry in job.record["outputs"]:
                outputs[entry["path"]] = (entry, job.record["rule"])
        for relative, (entry, rule) in sorted(outputs.items()):
            self.checked += 1
            path = self.root / relative
            if not path.is_file():
                self.damaged.setdefault(relative, f"missing (written by rule {rule})")
            elif file_sha256(path) != entry["sha256"]:
                self.damaged.setdefault(relative, f"content differs from the SHA-256 that rule "
                                                  f"{rule} recorded (damaged or edited)")
        for database, store in sorted(self.stores().items()):
            self.checked += 1
            try:
                check_store(self.root / database)
            except DataFileError as exc:
                self.damaged_stores[database] = store
                self.damaged[database] = _reason(exc)
        self.leftovers = self._leftovers(set(outputs) | {
            job.file.relative_to(self.root).as_posix() for job in self.records})
        return self

    def _leftovers(self, recorded):
        """Temporary files of interrupted atomic writes of recorded files."""
        folders = {os.path.dirname(path) for path in recorded}
        found = []
        for folder in sorted(folders):
            directory = self.root / folder
            if not directory.is_dir():
                continue
            for entry in sorted(directory.iterdir()):
                match = TEMP_FILE.match(entry.name)
                target = match and os.path.join(folder, match.group("target")).replace(os.sep, "/")
                if match and entry.is_file() and target.lstrip("/") in recorded:
                    found.append(entry)
        return found

    def report(self):
        """``[(path, reason)]`` of every damaged file of the folder."""
        rows = [(job.file, f"{job.file}: {job.error}") for job in self.damaged_records]
        rows += [(self.root / p, reason) for p, reason in sorted(self.damaged.items())]
        rows += [(p, "left-over temporary file of an interrupted write") for p in self.leftovers]
        return rows

    def repair(self):
        """Delete the damaged files, what was built from them, and their job records; return
        ``(deleted paths, number of jobs to rerun)``."""
        store_jobs = [job for job in self.records
                      if ((job.record or {}).get("store") or {}).get("database")
                      in self.damaged_stores]
        jobs = downstream_jobs(self.records, [p for p in self.damaged
                                              if p not in self.damaged_stores]
                               + [p for job in store_jobs for p in job.outputs])
        jobs += [job for job in store_jobs + self.damaged_records if job not in jobs]
        targets = [self.root / p for job in jobs for p in job.outputs] + [job.file for job in jobs]
        for database, store in self.damaged_stores.items():
            targets += store_files(self.root / database)
            if store.get("artifacts"):
                targets.append(self.root / store["artifacts"])
        targets += self.leftovers
        deleted = []
        for target in dict.fromkeys(targets):
            if target.is_dir() and not target.is_symlink():
                shutil.rmtree(target)
            elif target.exists() or target.is_symlink():
                target.unlink()
            else:
                continue
            deleted.append(target)
        return deleted, len(jobs)


# --------------------------------------------------------------------------------------------
# Folders without a manifest: the readers, by file name, never changed
# --------------------------------------------------------------------------------------------

def _checker(path, root):
    """The function that reads ``path`` the way the pipeline does, or None to skip the file."""
    relative = path.relative_to(root)
    top = relative.parts[0] if len(relative.parts) > 1 else ""
    if TEMP_FILE.match(path.name):
        def leftover(p):
            raise DataFileError(f"{p}: left-over temporary file of an interrupted write")
        return leftover
    if top == "mlflow":
        if path.suffix == ".db":
            return check_store
        if relative.parts == ("mlflow", "store.json"):
            return read_json
        return None  # MLflow's own artefacts
    if top == "value_grids" and path.suffix == ".npz":
        return load_value_grid
    if top == "data" and path.suffix == ".parquet":
        return read_shard
    if top == "models" and path.suffix in (".pt", ".skops"):
        return load_model
    if path.suffix == ".json":
        return read_json
    if top == "evaluation" and path.suffix == ".npz":
        return read_npz
    return None


#: the folders of an output folder written before the manifest (one of them marks it as one)
LEGACY_FOLDERS = ("value_grids", "data", "models", "evaluation", "mlflow")


def _legacy_damaged(root):
    damaged, checked = [], 0
    for folder, subfolders, files in os.walk(root):
        subfolders[:] = sorted(d for d in subfolders if d not in SKIPPED_FOLDERS)
        for name in sorted(files):
            path = Path(folder) / name
            check = _checker(path, root)
            if check is None:
                continue
            checked += 1
            try:
                check(path)
            except Exception as exc:  # noqa: BLE001 - any failure to read means damaged
                damaged.append((path, _reason(exc)))
    return damaged, checked


# --------------------------------------------------------------------------------------------
# The command
# --------------------------------------------------------------------------------------------

def _folders(root):
    root = Path(root)
    if not root.is_dir():
        raise DataFileError(f"{root}: folder not found")
    return [_Folder(found).check() for found in find_output_dirs(root)]


def find_damaged(root):
    """``([(path, reason)], number of artefacts checked)`` of every damaged artefact in the
    output folders at or below ``root`` (their manifests); with no manifest there, the files the
    pipeline's readers recognise by name."""
    folders = _folders(root)
    if not folders:
        if not any((Path(root) / name).is_dir() for name in LEGACY_FOLDERS):
            raise DataFileError(f"{root}: no pipeline output folder at or below it (none holds a "
                                f"manifest, .manifest/, and {root} itself has none of the "
                                f"folders {', '.join(LEGACY_FOLDERS)})", remedy=None)
        return _legacy_damaged(Path(root))
    return ([row for folder in folders for row in folder.report()],
            sum(folder.checked for folder in folders))


def repair(root):
    """Delete every damaged artefact at or below ``root`` and everything built from it (see the
    module docstring); return ``(deleted paths, number of jobs the next run reruns)``.
    Raises :class:`DataFileError` when there is no manifest (nothing is deleted then)."""
    folders = _folders(root)
    if not folders:
        raise DataFileError(f"{root}: no pipeline manifest (.manifest/) found at or below it, so "
                            f"nothing is known to be the pipeline's and nothing was deleted; "
                            f"delete the output folder and run the pipeline again", remedy=None)
    deleted, jobs = [], 0
    for folder in folders:
        gone, count = folder.repair()
        deleted += gone
        jobs += count
    return deleted, jobs


def main(argv=None):
    parser = argparse.ArgumentParser(prog="safeinit verify", description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("folder", help="an output folder (the config's output_dir, e.g. "
                                       "results/ci) or a folder above one (e.g. results)")
    parser.add_argument("--repair", "--delete", action="store_true", dest="repair",
                        help="delete the damaged files and everything built from them, so that "
                             "the next run of the pipeline rebuilds them")
    args = parser.parse_args(argv)
    try:
        damaged, checked = find_damaged(args.folder)
    except DataFileError as exc:
        print(f"verify: {exc}", file=sys.stderr)
        return 2
    for path, reason in damaged:
        print(f"DAMAGED {path}: {reason.removeprefix(f'{path}: ')}")
    if not damaged:
        print(f"verify: {checked} artefacts under {args.folder} checked, none damaged")
        return 0
    if not args.repair:
        print(f"verify: {len(damaged)} of {checked} artefacts damaged; run `python -m "
              f"safeinit.pipeline.verify {args.folder} --repair` to delete them and what was "
              f"built from them, then run the pipeline again to rebuild them", file=sys.stderr)
        return 1
    try:
        deleted, jobs = repair(args.folder)
    except DataFileError as exc:
        print(f"verify: {exc}", file=sys.stderr)
        return 2
    for path in deleted:
        print(f"deleted {path}")
    print(f"verify: {len(damaged)} damaged of {checked} artefacts; deleted {len(deleted)} files "
          f"(the damaged ones and those built from them, {jobs} jobs); run the pipeline again "
          f"(snakemake) to rebuild them")
    return 0


if __name__ == "__main__":
    sys.exit(main())
