"""The manifest of an output folder and ``verify --repair`` (issue 24.1-2), on a folder of made-up
jobs: every recorded file checked whatever its kind, nothing outside the manifest touched, and the
repair deletes exactly the damaged files and what was built from them. (The same on a real tiny
run, rebuilt by Snakemake: tests/workflow/test_workflow.py, ``test_repair_...``.)"""

import os
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from safeinit.core import io
from safeinit.core.manifest import (MANIFEST_DIR, artefact_kind, downstream_jobs,
                                    find_output_dirs, read_job_records, write_job_manifest)
from safeinit.pipeline import verify

# (rule, wildcards, inputs, outputs): a small pipeline in the shape of the real one
JOBS = [
    ("value_grid", {"setting": "v6_r4"}, [], ["value_grids/v6_r4.npz"]),
    ("data_shard", {"setting": "v6_r4", "n": "4", "shard": "000"}, ["value_grids/v6_r4.npz"],
     ["data/v6_r4/N4/shard000.parquet"]),
    ("train_mlp", {"setting": "v6_r4", "n": "4"}, ["data/v6_r4/N4/shard000.parquet"],
     ["models/v6_r4/N4/mlp.pt", "models/v6_r4/N4/mlp.json"]),
    ("evaluate_cells_N4", {"setting": "v6_r4"}, ["value_grids/v6_r4.npz", "models/v6_r4/N4/mlp.pt"],
     ["evaluation/v6_r4/N4/fixed0.npz", "evaluation/v6_r4/N4/fixed0.json"]),
    ("tables", {"setting": "v6_r4"}, ["evaluation/v6_r4/N4/fixed0.json"],
     ["tables/v6_r4_cells.csv"]),
    ("protocol_study_part", {"setting": "v6_r4", "protocol": "region"}, ["value_grids/v6_r4.npz"],
     ["protocol_study/v6_r4/region.csv"]),
    ("protocol_study", {}, ["protocol_study/v6_r4/region.csv"], ["tables/protocol_study.csv"]),
    ("mlflow_store", {}, [], ["mlflow/store.json"]),
    ("track_setting", {"setting": "v6_r4"}, ["mlflow/store.json", "models/v6_r4/N4/mlp.pt",
                                             "evaluation/v6_r4/N4/fixed0.json"],
     ["models/v6_r4/N4/mlp.mlflow.json"]),
]
TRACKING = {"mlflow_store", "track_setting"}
ALL_OUTPUTS = {path for *_, outputs in JOBS for path in outputs}


def _make_store(database, rows=2000):
    database.parent.mkdir(parents=True, exist_ok=True)
    with sqlite3.connect(database) as connection:
        connection.execute("create table runs (x)")
        connection.executemany("insert into runs values (?)", [(i,) for i in range(rows)])
    connection.close()


@pytest.fixture
def folder(tmp_path, monkeypatch):
    """``results/`` under ``tmp_path`` (the working folder) with the jobs of :data:`JOBS`
    recorded, the MLflow store beside them, and a foreign file the pipeline never wrote."""
    monkeypatch.chdir(tmp_path)
    root = Path("results")
    _make_store(root / "mlflow" / "mlflow.db")
    (root / "mlflow" / "artifacts" / "1").mkdir(parents=True)
    (root / "mlflow" / "artifacts" / "1" / "MLmodel").write_text("flavors: {}\n")
    for rule, wildcards, inputs, outputs in JOBS:
        for k, path in enumerate(outputs):
            target = root / path
            target.parent.mkdir(parents=True, exist_ok=True)
            if path.endswith(".csv"):
                target.write_text("n_vehicles,p_s\n3,61.5\n4,48.25\n")
            else:
                target.write_bytes(f"{rule} {k} ".encode() * 50)
        write_job_manifest(root, rule, wildcards, [root / p for p in inputs],
                           [root / p for p in outputs],
                           tracking_uri="sqlite:///results/mlflow/mlflow.db"
                           if rule in TRACKING else None)
    (root / "x.json").write_text('{"mine": true}\n')  # a user's file: no checksum, not recorded
    return tmp_path / "results"


def _closure(*rules):
    """Outputs of the named jobs and of every job downstream of them (by hand, from JOBS)."""
    chosen, grown = set(rules), True
    while grown:
        grown = False
        for rule, _, inputs, outputs in JOBS:
            upstream = {p for r, _, _, outs in JOBS if r in chosen for p in outs}
            if rule not in chosen and upstream & set(inputs):
                chosen.add(rule)
                grown = True
    return {p for rule, _, _, outputs in JOBS if rule in chosen for p in outputs}


def test_every_written_file_has_a_kind():
    kinds = {path: artefact_kind(path) for path in [
        "value_grids/v6_r4.npz", "data/v6_r4/N4/shard000.parquet", "models/v6_r4/N4/mlp.pt",
        "models/v6_r4/N4/gbm.skops", "selectors/v6_r4/N4/set_net.pt",
        "selectors/v6_r4/N4/interaction_gbm.skops", "scenes/v6_r4/N4/scenes000.npz",
        "evaluation/v6_r4/N4/fixed0.npz", "protocol_study/v6_r4/region.csv",
        "tables/protocol_study.csv", "figures/v6_r4/roc.png", "l_sweep/v6_r4/N4.json",
        "mlflow/store.json", "models/v6_r4/N4/mlp.mlflow.json",
        "robust/low/scenes/v6_r4/N3/scenes000.npz", "robust/value_grids/v6_r4.npz"]}
    assert list(kinds.values()) == [
        "grid", "shard", "model", "model", "selector", "selector", "scene_shard",
        "evaluation_cell", "study_part", "table", "figure", "metrics", "store_marker",
        "tracking_record", "scene_shard", "grid"]


def test_a_job_record_lists_outputs_with_checksums_and_inputs_inside_the_folder(folder):
    records = {job.record["rule"]: job for job in read_job_records(folder)}
    assert set(records) == {rule for rule, *_ in JOBS}
    mlp = records["train_mlp"].record
    assert mlp["inputs"] == ["data/v6_r4/N4/shard000.parquet"]
    assert [(e["path"], e["kind"]) for e in mlp["outputs"]] == [
        ("models/v6_r4/N4/mlp.pt", "model"), ("models/v6_r4/N4/mlp.json", "model_report")]
    assert mlp["outputs"][0]["sha256"] == io.sha256_bytes((folder / "models/v6_r4/N4/mlp.pt")
                                                          .read_bytes())
    assert records["track_setting"].record["store"] == {"database": "mlflow/mlflow.db",
                                                        "artifacts": "mlflow/artifacts"}
    assert (folder / MANIFEST_DIR / "train_mlp" / "n=4,setting=v6_r4.json").is_file()
    # an input outside the output folder is not recorded
    write_job_manifest(folder, "other", {}, ["/elsewhere/grid.npz"], [])
    assert read_job_records(folder)[-1].record["inputs"] == []


def test_the_jobs_to_rebuild_are_the_writer_and_everything_downstream(folder):
    records = read_job_records(folder)
    rules = lambda paths: sorted(job.record["rule"] for job in downstream_jobs(records, paths))
    assert rules(["models/v6_r4/N4/mlp.pt"]) == ["evaluate_cells_N4", "tables", "track_setting",
                                                 "train_mlp"]
    assert rules(["protocol_study/v6_r4/region.csv"]) == ["protocol_study", "protocol_study_part"]
    assert rules(["tables/protocol_study.csv", "not/recorded.csv"]) == ["protocol_study"]
    assert len(rules(["value_grids/v6_r4.npz"])) == len(JOBS) - 1  # all but the store's


def test_clean_folder_verifies_from_itself_and_from_a_parent(folder, capsys):
    assert verify.main([str(folder)]) == 0
    assert verify.main([str(folder.parent)]) == 0
    out = capsys.readouterr().out
    assert f"{len(ALL_OUTPUTS) + 1} artefacts" in out  # every output and the store
    assert find_output_dirs(folder.parent) == [Path(folder.parent) / "results"]


DAMAGES = {
    # name: (file, damage, the jobs whose outputs the repair deletes with what lies downstream)
    "study part, one number edited": ("protocol_study/v6_r4/region.csv",
                                      lambda b: b.replace(b"48.25", b"48.26"),
                                      ("protocol_study_part",)),
    "grid truncated": ("value_grids/v6_r4.npz", lambda b: b[:-20], ("value_grid",)),
    "model byte flipped": ("models/v6_r4/N4/mlp.pt", lambda b: bytes([b[0] ^ 1]) + b[1:],
                           ("train_mlp",)),
    "shard deleted": ("data/v6_r4/N4/shard000.parquet", None, ("data_shard",)),
    "metrics JSON edited": ("evaluation/v6_r4/N4/fixed0.json", lambda b: b + b" ",
                            ("evaluate_cells_N4",)),
    "table edited": ("tables/v6_r4_cells.csv", lambda b: b.replace(b"61.5", b"61.6"),
                     ("tables",)),
    "store truncated": ("mlflow/mlflow.db", lambda b: b[:len(b) // 3],
                        ("mlflow_store", "track_setting")),
}


@pytest.mark.parametrize("name", DAMAGES)
def test_damage_is_found_and_repair_deletes_it_with_its_downstream_files_only(folder, name,
                                                                               capsys):
    relative, damage, rules = DAMAGES[name]
    path = folder / relative
    (folder / "mlflow" / "mlflow.db-journal").write_bytes(b"")  # an empty journal: not hot
    if damage is None:
        path.unlink()
    else:
        path.write_bytes(damage(path.read_bytes()))
    capsys.readouterr()
    for where in (folder, folder.parent):  # from the output folder or a folder above it
        assert verify.main([str(where)]) == 1
        listed = [line.split()[1].rstrip(":") for line in capsys.readouterr().out.splitlines()
                  if line.startswith("DAMAGED")]
        assert listed == [str(path)]
    before = {p for p in folder.rglob("*") if p.is_file()}
    assert verify.main([str(folder.parent), "--repair"]) == 0
    after = {p for p in folder.rglob("*") if p.is_file()}
    expected = _closure(*rules)
    if "mlflow_store" in rules:  # the whole store: database, its journal, artifacts, marker
        expected |= {"mlflow/mlflow.db", "mlflow/mlflow.db-journal", "mlflow/artifacts/1/MLmodel"}
    gone = {p.relative_to(folder).as_posix() for p in before - after
            if MANIFEST_DIR not in p.parts}
    assert gone == expected - ({relative} if damage is None else set())
    assert (folder / "x.json").read_text() == '{"mine": true}\n'  # never the user's files
    # the records of the deleted jobs go with their files: the folder verifies clean until the
    # next run writes them again
    left = {job.record["rule"] for job in read_job_records(folder)}
    assert left == {rule for rule, _, _, outputs in JOBS if not set(outputs) & expected}
    assert verify.main([str(folder)]) == 0


def test_a_damaged_job_record_counts_its_files_as_damaged(folder, capsys):
    record = folder / MANIFEST_DIR / "tables" / "setting=v6_r4.json"
    record.write_text(record.read_text().replace('"tables"', '"tablez"'))
    assert verify.main([str(folder)]) == 1
    out = capsys.readouterr().out
    assert f"DAMAGED {record}" in out and "checksum" in out
    assert verify.main([str(folder), "--repair"]) == 0
    assert not record.exists() and not (folder / "tables/v6_r4_cells.csv").exists()
    assert (folder / "tables/protocol_study.csv").exists()


def test_a_left_over_temporary_file_of_a_recorded_output_is_found_and_removed(folder, capsys):
    leftover = folder / "tables" / ".v6_r4_cells.csv.ab12_x.tmp.csv"
    foreign = folder / "tables" / ".notes.ab12_x.tmp.csv"  # not a recorded file's name
    leftover.write_text("half")
    foreign.write_text("mine")
    assert verify.main([str(folder)]) == 1
    assert f"DAMAGED {leftover}: left-over temporary file" in capsys.readouterr().out
    assert verify.main([str(folder), "--repair"]) == 0
    assert not leftover.exists() and foreign.exists()
    assert (folder / "tables/v6_r4_cells.csv").exists()  # the output itself was intact


def _kill_mid_transaction(database):
    """A writer that dies (SIGKILL) inside a transaction: a hot journal beside ``database``."""
    code = ("import os, signal, sqlite3, sys\n"
            "c = sqlite3.connect(sys.argv[1], isolation_level=None)\n"
            "c.execute('PRAGMA cache_size=1')\n"
            "c.execute('BEGIN IMMEDIATE')\n"
            "c.execute('UPDATE runs SET x = -x')\n"
            "os.kill(os.getpid(), signal.SIGKILL)\n")
    proc = subprocess.run([sys.executable, "-c", code, str(database)])
    assert proc.returncode == -signal.SIGKILL


def test_a_hot_journal_of_a_killed_writer_is_rolled_back_not_called_damage(folder, capsys):
    database = folder / "mlflow" / "mlflow.db"
    _kill_mid_transaction(database)
    journal = Path(f"{database}-journal")
    assert journal.is_file() and journal.stat().st_size > 0
    with pytest.raises(sqlite3.OperationalError, match="readonly"):  # what a read-only check sees
        connection = sqlite3.connect(f"{database.resolve().as_uri()}?mode=ro", uri=True)
        connection.execute("select count(*) from runs").fetchone()
    connection.close()
    assert verify.main([str(folder)]) == 0
    with sqlite3.connect(database) as connection:  # the history is kept: rolled back, not lost
        assert connection.execute("select min(x), count(*) from runs").fetchone() == (0, 2000)
    connection.close()


def test_a_folder_without_a_manifest_is_checked_by_its_readers_and_never_changed(tmp_path,
                                                                                capsys):
    root = tmp_path / "old"
    io.write_json_atomic(root / "evaluation/v6_r4/N4/fixed0.json", {"a": 1})
    edited = root / "evaluation/v6_r4/N4/fixed0.json"
    edited.write_text(edited.read_text().replace('"a": 1', '"a": 2'))
    (root / ".venv" / "lib").mkdir(parents=True)
    (root / ".venv" / "lib" / "x.json").write_text("not json")  # never searched
    assert verify.main([str(root)]) == 1
    assert [line.split()[1].rstrip(":") for line in capsys.readouterr().out.splitlines()
            if line.startswith("DAMAGED")] == [str(edited)]
    assert verify.main([str(root), "--repair"]) == 2
    assert "no pipeline manifest" in capsys.readouterr().err
    assert edited.exists()


def test_a_folder_that_is_no_output_folder_is_refused_naming_it(tmp_path, capsys):
    (tmp_path / "benchmarks").mkdir()
    (tmp_path / "benchmarks" / "record.json").write_text("{}")  # no checksum, not the pipeline's
    assert verify.main([str(tmp_path)]) == 2
    assert f"{tmp_path}: no pipeline output folder" in capsys.readouterr().err


def test_a_rule_script_records_its_job_after_its_body(tmp_path, monkeypatch):
    """workflow/scripts/_common.run_logged: the body's outputs, then the job's record (with the
    store of a rule that has a ``tracking_uri`` param); a failing body records nothing."""
    from types import SimpleNamespace

    import importlib.util

    monkeypatch.chdir(tmp_path)
    # loaded by its path under a name of its own: `import _common` would shadow (or be shadowed
    # by) benchmarks/_common.py in the same test session
    path = Path(__file__).resolve().parents[2] / "workflow" / "scripts" / "_common.py"
    spec = importlib.util.spec_from_file_location("workflow_scripts_common", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    run_logged = module.run_logged

    def job(rule, **params):
        return SimpleNamespace(rule=rule, wildcards={"setting": "v6_r4"},
                               input=["out/value_grids/v6_r4.npz"], output=["out/tables/t.csv"],
                               params=SimpleNamespace(**params), log=[f"out/logs/{rule}.log"],
                               config={"output_dir": "out"})

    def fails(logger):
        raise ValueError("no")

    with pytest.raises(ValueError):
        run_logged(job("tables"), "tables", fails)
    assert not (tmp_path / "out" / MANIFEST_DIR).exists()
    run_logged(job("tables", tracking_uri="sqlite:///out/mlflow/mlflow.db"), "tables",
               lambda logger: io.write_text_atomic("out/tables/t.csv", "a\n1\n"))
    (record,) = read_job_records(tmp_path / "out")
    assert record.record["inputs"] == ["value_grids/v6_r4.npz"] and record.outputs == ["tables/t.csv"]
    assert record.record["store"] == {"database": "mlflow/mlflow.db", "artifacts": "mlflow/artifacts"}
    assert "manifest" in (tmp_path / "out/logs/tables.log").read_text().splitlines()[-1]
