"""Check every artefact under an output folder; list the damaged ones, or delete them.

``python -m safeinit.pipeline.verify OUTPUT_DIR [--delete]`` (no Snakemake needed) reads every file the
pipeline wrote under ``OUTPUT_DIR`` with the same checked reader the pipeline uses:

- value grids ``value_grids/*.npz`` (array checksum, shapes, finite values);
- data shards ``data/**/*.parquet`` (content checksum, row count);
- models ``models/**/*.pt`` and ``*.skops`` (checksum of every tensor / archive member, safe load);
- every ``.json`` written by the pipeline (embedded checksum; ``io.read_json``) and the
  evaluation runs ``evaluation/**/*.npz`` (array checksum; ``io.read_npz``);
- the MLflow store ``mlflow/*.db`` (SQLite ``PRAGMA quick_check``; MLflow's own files under
  ``mlflow/`` are otherwise not ours to check);
- left-over temporary files of interrupted atomic writes (``.NAME.XXXX.tmp.SUFFIX``).

It prints one line per damaged file and exits 1 if there is any. With ``--delete`` it deletes
them (for a damaged MLflow store also its marker ``mlflow/store.json``), so that the next run of
the pipeline rebuilds exactly those files and what depends on them. This is the remedy for a
damaged file whose time stamp did not change: Snakemake decides on time stamps and says
"Nothing to be done" for it.
"""

import argparse
import re
import sys
from pathlib import Path

from safeinit.core.io import DataFileError, read_json, read_npz
from safeinit.tracking import check_sqlite_store
from safeinit.datasets.run_shards import read_shard
from safeinit.models.kinds import load_model
from safeinit.reach.value_grid import load_value_grid

TEMP_FILE = re.compile(r"^\..+\.[A-Za-z0-9_]+\.tmp(\..*)?$")  # see io.atomic_path
SKIPPED_DIRS = (".snakemake",)


_check_sqlite = check_sqlite_store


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
            return _check_sqlite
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


def find_damaged(output_dir):
    """``[(path, reason)]`` of every damaged artefact under ``output_dir``, and the number of
    files checked."""
    root = Path(output_dir)
    if not root.is_dir():
        raise DataFileError(f"{root}: output folder not found")
    damaged, checked = [], 0
    for path in sorted(root.rglob("*")):
        if not path.is_file() or any(part in SKIPPED_DIRS for part in path.parts):
            continue
        check = _checker(path, root)
        if check is None:
            continue
        checked += 1
        try:
            check(path)
        except Exception as exc:  # noqa: BLE001 - any failure to read means damaged
            reason = str(exc).split("; delete ")[0]
            damaged.append((path, reason))
    return damaged, checked


def delete_damaged(damaged, output_dir):
    """Delete the damaged files (and the store marker with a damaged MLflow store); return the
    deleted paths."""
    deleted = []
    for path, _ in damaged:
        targets = [path]
        if path.suffix == ".db" and path.parent == Path(output_dir) / "mlflow":
            targets.append(path.parent / "store.json")
        for target in targets:
            if target.exists():
                target.unlink()
                deleted.append(target)
    return deleted


def main(argv=None):
    parser = argparse.ArgumentParser(prog="safeinit verify", description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("output_dir", help="the config's output_dir, e.g. results")
    parser.add_argument("--delete", action="store_true",
                        help="delete the damaged files so that the next run rebuilds them")
    args = parser.parse_args(argv)
    try:
        damaged, checked = find_damaged(args.output_dir)
    except DataFileError as exc:
        print(f"verify: {exc}", file=sys.stderr)
        return 2
    for path, reason in damaged:
        print(f"DAMAGED {path}: {reason.removeprefix(f'{path}: ')}")
    if not damaged:
        print(f"verify: {checked} artefacts under {args.output_dir} checked, none damaged")
        return 0
    if args.delete:
        for path in delete_damaged(damaged, args.output_dir):
            print(f"deleted {path}")
        print(f"verify: deleted {len(damaged)} damaged of {checked} artefacts; the next run of "
              f"the pipeline rebuilds them")
        return 0
    print(f"verify: {len(damaged)} of {checked} artefacts damaged; run `python -m safeinit.pipeline.verify "
          f"{args.output_dir} --delete` to delete them, then run the pipeline again to rebuild "
          f"them", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
