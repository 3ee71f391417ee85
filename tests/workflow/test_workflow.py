"""The workflow as a user drives it: end to end, reruns, reproduction, kill and resume, report.

Each test runs Snakemake in a temporary working directory on the tiny configuration of
``config/ci.yaml`` (outputs under ``results/`` of that directory). One complete run is shared by
the tests of this module: it is built as a user's run that is killed at every stage and resumed
(``tests/_snakemake_runs.py``), so the reproduction check compares a resumed run with the
expected tables (the SLURM test compares a run from scratch). Tests that change a run make a copy.
"""

import copy
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from _snakemake_runs import kill_at_every_stage
from conftest import REPO, SNAKEMAKE  # noqa: E402

pytestmark = pytest.mark.slow


def tiny_config():
    from safeinit.pipeline.config import read_config_file

    config = read_config_file(REPO / "config" / "ci.yaml")  # resolves its `base:`
    config["output_dir"] = "results"
    config["mlflow"]["tracking_uri"] = "sqlite:///results/mlflow/mlflow.db"
    return config


def write_config(workdir, config, name="config.yaml"):
    path = Path(workdir) / name
    path.write_text(yaml.safe_dump(config, sort_keys=False))
    return path


def snakemake(workdir, *args, config="config.yaml", snakefile=REPO / "Snakefile", check=True,
              timeout=900):
    cmd = [str(SNAKEMAKE), "-s", str(snakefile), "-d", str(workdir), "--configfile",
           str(Path(workdir) / config), "--cores", "2", *args]
    env = dict(os.environ, MLFLOW_DISABLE_TELEMETRY="true")
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    if check and proc.returncode != 0:
        raise AssertionError(f"snakemake {' '.join(args)} failed ({proc.returncode}):\n"
                             f"{proc.stdout[-3000:]}\n{proc.stderr[-6000:]}")
    return proc


def summary(workdir, config="config.yaml", snakefile=REPO / "Snakefile"):
    """``{(rule, output file): plan}`` from `snakemake --summary`."""
    out = snakemake(workdir, "--summary", config=config, snakefile=snakefile).stdout
    lines = [line.split("\t") for line in out.splitlines() if "\t" in line]
    header = lines[0]
    rule_col, plan_col = header.index("rule"), header.index("plan")
    return {(row[rule_col], row[0]): row[plan_col] for row in lines[1:]}


def planned(workdir, config="config.yaml", snakefile=REPO / "Snakefile"):
    """(rule, output file) pairs that `snakemake --summary` plans to update."""
    return {key for key, plan in summary(workdir, config, snakefile).items() if plan != "no update"}


@pytest.fixture(scope="session")
def tiny_run_build(tmp_path_factory):
    """``(workdir, stages killed, problems)``: the tiny run, killed with SIGKILL (its whole process
    group) during the store's creation, data generation, training and MLflow tracking, and
    resumed each time; ``problems`` lists every data shard found unreadable after a kill (none
    may pass for complete)."""
    from safeinit.datasets.run_shards import read_shard

    workdir = tmp_path_factory.mktemp("tiny_run")
    write_config(workdir, tiny_config())
    problems = []

    def check_shards(stage):
        for shard in (workdir / "results" / "data").rglob("*.parquet"):
            try:
                read_shard(shard)
            except Exception as exc:  # noqa: BLE001 (any failure to read is the finding)
                problems.append(f"after the kill at {stage}: {shard}: {exc}")

    killed = kill_at_every_stage(workdir, check_shards)
    return workdir, killed, problems


@pytest.fixture(scope="session")
def tiny_run(tiny_run_build):
    """The one complete tiny run every planning (`--summary`) test of the session reads."""
    return tiny_run_build[0]


def test_end_to_end_builds_tables_models_and_mlflow_runs(tiny_run):
    tables = tiny_run / "results" / "tables"
    # the reproduction check: the run, killed at every stage and resumed, gives the committed
    # tables byte for byte (the SLURM test checks a run from scratch)
    from safeinit.pipeline.reproduce import compare_tables

    problems = compare_tables(tables, REPO / "tests" / "expected" / "ci_tables")
    assert problems == [], "\n".join(problems)
    layout = pd.read_csv(tables / "v6_r4_paper_layout.csv", dtype=str)
    assert list(layout["strategy"]) == ["Learned", "Random"] * 2
    assert list(layout["N"]) == ["3", "3", "4", "4"]
    assert (layout.filter(like="N_fixed=3").iloc[:2] == "-").all().all()  # N=3: no N_fixed=3
    assert (layout.filter(like="N_fixed=3").iloc[2:] != "-").all().all()
    cells = pd.read_csv(tables / "v6_r4_cells.csv")
    assert len(cells) == 3 + 4
    assert cells["oracle_p_s"].ge(cells["learned_p_s"]).all()
    comparison = pd.read_csv(tables / "v6_r4_comparison.csv")
    assert set(comparison["n_vehicles"]) == {4}  # the paper has no N = 3
    study = pd.read_csv(tables / "protocol_study.csv")
    assert sorted(set(study["protocol"])) == ["box_jitter", "jittered", "region"]
    assert len(study) == 3 * (3 + 4)
    for model in ("mlp", "logistic", "gbm"):
        info = yaml.safe_load((tiny_run / f"results/models/v6_r4/N4/{model}.mlflow.json").read_text())
        assert info["model_version"] >= 1 and info["run_id"]
    assert planned(tiny_run) == set()  # a finished run plans nothing


def _run_ids(record):
    """Every ``run_id`` in a ``*.mlflow.json`` record (the selectors' record holds one per
    selector)."""
    if isinstance(record, dict):
        found = [record["run_id"]] if "run_id" in record else []
        return found + [r for value in record.values() for r in _run_ids(value)]
    return []


def test_the_killed_and_resumed_run_left_one_mlflow_run_per_key(tiny_run_build, tmp_path):
    """Killed at every stage (during tracking too) and resumed: no run left RUNNING, the one the
    kill interrupted marked KILLED and found again by its key, one finished run per key and per
    run file, no model version registered twice, no stray experiment."""
    import mlflow

    tiny_run, killed, problems = tiny_run_build
    assert problems == [], "\n".join(problems)
    assert "track_setting" in killed and "train" in killed, killed
    results = tiny_run / "results"
    uri = f"sqlite:///{results}/mlflow/mlflow.db"
    client = mlflow.MlflowClient(tracking_uri=uri, registry_uri=uri)
    experiment = client.get_experiment_by_name("safeinit-ci")
    runs = client.search_runs([experiment.experiment_id],
                              run_view_type=mlflow.entities.ViewType.ALL)
    statuses = [r.info.status for r in runs]
    assert "RUNNING" not in statuses
    assert "KILLED" in statuses  # the run the kill interrupted, found again by its key
    finished = [r for r in runs if r.info.status == "FINISHED"
                and r.info.lifecycle_stage == "active"]
    keys = [r.data.tags["safeinit.run_key"] for r in finished]
    assert len(keys) == len(set(keys)), "two finished runs of one key"
    # the run files of the last pass name exactly the finished runs, each run once
    recorded = [run_id for path in results.rglob("*mlflow.json")
                for run_id in _run_ids(yaml.safe_load(path.read_text()))]
    assert len(recorded) == len(set(recorded)), "one run named by two run files"
    assert set(recorded) == {r.info.run_id for r in finished}
    for model in client.search_registered_models():
        versions = client.search_model_versions(f"name = '{model.name}'")
        checksums = [v.tags["safeinit.model_sha256"] for v in versions]
        assert len(checksums) == len(set(checksums)), f"{model.name}: a model registered twice"
    assert {e.name for e in client.search_experiments()} == {"safeinit-ci"}
    # the evaluation run of N = 4 carries the figures of N = 4 and of the setting, no other N's
    evaluation = yaml.safe_load((results / "evaluation/v6_r4/N4/mlflow.json").read_text())
    figures = {a.path for a in client.list_artifacts(evaluation["run_id"], "figures")}
    assert figures == {f"figures/{name}.png" for name in
                       ("chosen_starts", "snapshots", "snapshots_fixed", "roc", "success",
                        "value_grid")}
    local = Path(client.download_artifacts(evaluation["run_id"], "figures/roc.png", str(tmp_path)))
    assert local.read_bytes() == (results / "figures/v6_r4/N4/roc.png").read_bytes()
    assert not list((results / "mlflow").glob(".*.building"))


def test_every_figure_is_a_non_empty_png_and_the_report_builds(tiny_run):
    import matplotlib.image

    root = tiny_run / "results" / "figures"
    figures = sorted(root.rglob("*.png"))
    # what each figure shows is tested on synthetic inputs (tests/report/test_figures.py, the
    # studies' tests); here: the figures of the run, each a decodable image with something drawn
    assert sorted(p.relative_to(root).as_posix() for p in figures) == sorted(
        ["v6_r4/value_grid.png", "v6_r4/success.png"]
        + [f"v6_r4/N{n}/{name}.png" for n in (3, 4)
           for name in ("chosen_starts", "snapshots", "snapshots_fixed", "roc")]
        + ["protocol_study.png", "v6_r4/l_sweep.png", "selector_closure.png", "any_n_closure.png"])
    for path in figures:
        data = path.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000, path
        image = matplotlib.image.imread(path)
        assert image.ndim == 3 and min(image.shape[:2]) > 200, (path, image.shape)
        assert float(image.std()) > 0.02, path  # not a blank canvas
    report = tiny_run / "report.html"
    snakemake(tiny_run, "--report", str(report))
    assert report.stat().st_size > 100_000
    entries = _report_entries(report.read_text())
    # every figure and the three table pages, each labelled (setting, N, kind)
    assert set(entries) == {f"results/figures/{p.relative_to(root).as_posix()}" for p in figures} | {
        f"results/report/v6_r4_{table}.html" for table in ("paper_layout", "cells", "selectors")}
    assert all(set(entry["labels"]) == {"setting", "N", "kind"} for entry in entries.values())
    assert entries["results/figures/v6_r4/N4/snapshots_fixed.png"]["labels"] == {
        "setting": "v6_r4", "N": "4", "kind": "snapshots, N_fixed > 0"}
    assert entries["results/report/v6_r4_cells.html"]["labels"]["kind"] == "cells table"
    # the tables scroll sideways and hold every row of their CSV
    for table in ("cells", "selectors"):
        page = _data(entries[f"results/report/v6_r4_{table}.html"])
        assert '<div class="scroll"><table>' in page and "overflow-x: auto" in page
        rows = len(pd.read_csv(tiny_run / "results" / "tables" / f"v6_r4_{table}.csv"))
        assert page.count("<tr>") == rows + 1
    # the paper-layout caption says what its N_col column is; the main page names the selectors
    assert "N_col_per_run</tt> (violations per run" in (
        entries["results/report/v6_r4_paper_layout.html"]["caption"])
    assert "set_net" in report.read_text().split('<script id="results">')[0]


def _report_entries(page):
    """``{path: entry}`` of the results a Snakemake 9 report embeds (its ``var results``)."""
    import json
    import re

    found = re.search(r"var results = (\{.*?\});?\s*</script>", page, re.S)
    assert found, "no results in the report"
    return json.loads(found.group(1))


def _data(entry):
    """The text of an embedded report entry (its base64 ``data_uri``)."""
    import base64

    return base64.b64decode(entry["data_uri"].split(",", 1)[1]).decode()


def _family(rule):
    """The rule family: evaluate_cells_N<n> (one rule per N of the config) is evaluate_cells, and
    zero_shot_cells_N<n> zero_shot_cells."""
    for family in ("evaluate_cells", "zero_shot_cells"):
        if rule.startswith(f"{family}_N"):
            return family
    return rule


def _changed(tiny_run, mutate, name):
    config = tiny_config()
    mutate(config)
    write_config(tiny_run, config, name)
    return planned(tiny_run, config=name)


def test_changing_nothing_or_key_order_plans_nothing(tiny_run):
    assert _changed(tiny_run, lambda c: None, "same.yaml") == set()

    def reorder(config):
        config["settings"]["v6_r4"] = dict(reversed(list(config["settings"]["v6_r4"].items())))
        config["training"]["gbm"] = dict(reversed(list(config["training"]["gbm"].items())))
        config["vehicle"] = dict(reversed(list(config["vehicle"].items())))
        config["data"]["runs"] = dict(reversed(list(config["data"]["runs"].items())))

    assert _changed(tiny_run, reorder, "reordered.yaml") == set()


def test_changing_n_runs_plans_only_evaluation_and_tables(tiny_run):
    plan = _changed(tiny_run, lambda c: c["evaluation"].__setitem__("n_runs", 12), "n_runs.yaml")
    rules = {_family(rule) for rule, _ in plan}
    assert "evaluate_cells" in rules and "tables" in rules
    assert rules <= {"evaluate_cells", "tables", "track_setting", "fig_success",
                     "figures_n", "score_selectors", "report_table",
                     "report_table_cells", "report_table_selectors",
                     "fig_selector_closure",
                     # set_net_any's table of every cell; its zero-shot cells have n_runs runs too
                     "zero_shot_cells", "any_n_table", "any_n_figure", "track_set_net_any"}


def test_changing_hidden_size_plans_training_and_evaluation_of_that_n_only(tiny_run):
    plan = _changed(tiny_run, lambda c: c["training"]["mlp"]["hidden_units"].__setitem__("4", 12),
                    "hidden.yaml")
    rules = {_family(rule) for rule, _ in plan}
    assert {"train_mlp", "evaluate_cells", "track_setting"} <= rules
    assert not rules & {"value_grid", "data_shard", "train_logistic", "train_gbm", "mlflow_store"}
    # the setting's tables hold every N, so they and what logs them (one MLflow logging job per
    # setting; it reuses the runs whose inputs did not change) rerun; every other planned file is
    # of N = 4
    # (so do the per-setting L-sweep table and figure, and the report's table)
    per_n_files = [f for rule, f in plan if rule not in ("tables", "fig_success", "track_setting",
                                                               "score_selectors", "report_table",
                                                               "report_table_cells",
                                                               "report_table_selectors",
                                                               "l_sweep_table",
                                                               "fig_selector_closure",
                                                               "any_n_table", "any_n_figure",
                                                               "track_set_net_any")]
    # (the L sweep keeps one file per N: l_sweep/<setting>/N4.json)
    assert per_n_files and all("/N4/" in f or f.endswith("/N4.json") for f in per_n_files), \
        per_n_files
    assert not any("/N4/logistic" in f or "/N4/gbm" in f for rule, f in plan
                   if rule != "track_setting")


def test_changing_grid_resolution_plans_everything(tiny_run):
    plan = _changed(tiny_run, lambda c: c["value_grid"].__setitem__("n_points", [33, 33, 33]),
                    "grid.yaml")
    # every output of the pipeline but the store marker (the store does not depend on the grid)
    everything = {key for key in summary(tiny_run) if key[0] != "mlflow_store"}
    assert len(everything) > 50
    assert plan == everything


def _copy_repository(root):
    """A scratch copy of what a run reads (Snakefile, workflow/, src/, config files)."""
    root.mkdir()
    for name in ("Snakefile", "workflow", "src", "config", "config.yaml"):
        src = REPO / name
        if src.is_dir():
            shutil.copytree(src, root / name, copy_function=shutil.copy2,
                            ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        else:
            shutil.copy2(src, root / name)
    return root


def _rule_scripts(root):
    """``[(rule name pattern, script)]`` of the rule files (a rule made in a loop: its prefix)."""
    import re

    found = []
    for smk in (root / "workflow" / "rules").glob("*.smk"):
        for block in re.split(r"\n(?=rule |for _|    rule:)", smk.read_text())[1:]:
            script = re.search(r'"\.\./scripts/(\w+\.py)"', block)
            name = re.match(r"rule (\w+):", block) or re.search(r'name:\s*f"(\w+?)\{', block)
            if script and name:
                found.append((name.group(1), script.group(1), block.startswith("rule ")))
    return found


def _statuses(workdir, snakefile):
    """``{rule: set of statuses}`` from `snakemake --summary` ("params changed", "updated input
    files", "ok", ...). Snakemake 9.27.1 reports a job whose input an upstream rerun updates as
    "updated input files" whatever else changed (and its `--list-changes params` lists every
    output, changed or not), so a code change is seen at the top of what reruns."""
    out = snakemake(workdir, "--summary", snakefile=snakefile).stdout
    lines = [line.split("\t") for line in out.splitlines() if "\t" in line]
    header = lines[0]
    rule_col, status_col = header.index("rule"), header.index("status")
    found = {}
    for row in lines[1:]:
        found.setdefault(row[rule_col], set()).add(row[status_col])
    return found


def _code_changed(workdir, snakefile):
    return {rule for rule, statuses in _statuses(workdir, snakefile).items()
            if "params changed" in statuses}


def test_editing_a_module_reruns_exactly_the_rules_whose_scripts_import_it(tiny_run, tmp_path):
    """Edit one package module in a scratch copy (keeping its date): the rules whose scripts reach
    it by imports (safeinit.core.codedeps) plan to rerun for their code, no other; the copy itself,
    elsewhere on disk, plans nothing."""
    from safeinit.core.codedeps import script_closure

    root = _copy_repository(tmp_path / "repo")
    snakefile = root / "Snakefile"
    assert planned(tiny_run, snakefile=snakefile) == set()
    scripts = _rule_scripts(root)
    all_rules = set(_statuses(tiny_run, snakefile))

    def edit(module):
        path = root / "src" / "safeinit" / (module.replace(".", "/") + ".py")
        stat, text = path.stat(), path.read_text()
        path.write_text(text + "\n# an edit\n")
        os.utime(path, (stat.st_atime, stat.st_mtime))  # same date: only the content changed
        return lambda: (path.write_text(text), os.utime(path, (stat.st_atime, stat.st_mtime)))

    def reaching(module):
        expected = set()
        for pattern, script, exact in scripts:
            if f"safeinit.{module}" in script_closure(root / "workflow" / "scripts" / script,
                                                      root / "src" / "safeinit")[1]:
                expected |= {r for r in all_rules if r == pattern or not exact and r.startswith(pattern)}
        return expected

    # by hand: only the report tables' script imports report.tables, only the value grid's the
    # solver
    undo = edit("report.tables")
    report_tables = {"report_table", "report_table_cells", "report_table_selectors"}
    assert {rule for rule, _ in planned(tiny_run, snakefile=snakefile)} == report_tables
    assert _code_changed(tiny_run, snakefile) == report_tables == reaching("report.tables")
    undo()
    undo = edit("reach.hj_solver")
    assert _code_changed(tiny_run, snakefile) == {"value_grid"} == reaching("reach.hj_solver")
    undo()
    # the simulator: what simulates from the grid reruns for its code, what follows for its input
    edit("sim.simulator")
    statuses = _statuses(tiny_run, snakefile)
    changed = _code_changed(tiny_run, snakefile)
    assert {"data_shard", "protocol_study_part", "three_vehicle_check"} <= changed
    assert changed <= reaching("sim.simulator")
    assert "value_grid" not in reaching("sim.simulator") and statuses["value_grid"] == {"ok"}
    assert not reaching("sim.simulator") & {"tables", "report_table", "report_table_cells"}
    assert "mlflow_store" not in changed  # no code param: an existing store is never made again
    assert {"evaluate_cells", "score_selectors", "figures_n"} <= {_family(r) for r in reaching("sim.simulator")}


STUDY_RULES = {"protocol_study_part", "protocol_study", "fig_protocol_study",
               "three_vehicle_check", "l_sweep_cells", "l_sweep_table"}
STUDIES = ("protocol_study", "three_vehicle_check", "l_sweep")


def test_after_the_default_run_the_studies_config_plans_only_the_studies(tiny_run, tmp_path):
    """config.yaml leaves the studies off, config/studies.yaml is it with them on: on a finished
    default run the studies config plans exactly the study jobs. The default run is the tiny run
    without the studies' outputs (every other job has the same params in both configs)."""
    plan = summary(tiny_run)
    assert {rule for rule, _ in plan} >= STUDY_RULES
    work = tmp_path / "work"
    shutil.copytree(tiny_run, work, symlinks=True, copy_function=shutil.copy2)
    for rule, file in plan:
        if rule in STUDY_RULES:
            (work / file).unlink()
    default = tiny_config()
    for key in STUDIES:
        default[key] = None
    write_config(work, default, "default.yaml")
    assert planned(work, config="default.yaml") == set()  # the default run is complete
    studies = {(rule, file) for rule, file in plan if rule in STUDY_RULES}
    assert planned(work) == studies  # config.yaml of the tiny run: ci.yaml, studies on


def test_bad_config_stops_before_any_job(tmp_path):
    config = tiny_config()
    config["value_grid"]["n_points"] = [2, 31, 31]
    write_config(tmp_path, config)
    proc = snakemake(tmp_path, check=False)
    assert proc.returncode != 0
    assert "value_grid.n_points[0]" in proc.stdout + proc.stderr
    assert not (tmp_path / "results").exists()
    config = copy.deepcopy(tiny_config())
    config["evaluation"]["n_candidates"] = 0
    write_config(tmp_path, config)
    proc = snakemake(tmp_path, "-n", check=False)
    assert proc.returncode != 0 and "evaluation.n_candidates" in proc.stdout + proc.stderr


def test_corrupted_grid_fails_the_consuming_rule_naming_the_file(tiny_run, tmp_path):
    work = tmp_path / "work"
    shutil.copytree(tiny_run, work, symlinks=True, copy_function=shutil.copy2,
                    ignore=shutil.ignore_patterns("mlflow"))
    grid = work / "results" / "value_grids" / "v6_r4.npz"
    data = bytearray(grid.read_bytes())
    data[len(data) // 2: len(data) // 2 + 64] = bytes(64)
    grid.write_bytes(bytes(data))
    stat = (tiny_run / "results" / "value_grids" / "v6_r4.npz").stat()
    os.utime(grid, (stat.st_atime, stat.st_mtime))  # same date: only the content is bad
    target = "results/evaluation/v6_r4/N3/fixed0.json"
    proc = snakemake(work, "--force", target, check=False)
    assert proc.returncode != 0
    output = proc.stdout + proc.stderr
    assert "DataFileError: results/value_grids/v6_r4.npz: not a readable value grid" in output
    assert "python -m safeinit.pipeline.verify OUTPUT_DIR --repair" in output  # and says how to recover


def test_selectors_are_tracked_and_the_choose_command_uses_the_registry(tiny_run, tmp_path):
    import json

    import mlflow

    results = tiny_run / "results"
    uri = f"sqlite:///{results}/mlflow/mlflow.db"
    client = mlflow.MlflowClient(tracking_uri=uri, registry_uri=uri)
    runs = json.loads((results / "selectors/v6_r4/mlflow.json").read_text())["runs"]
    assert {"paper_mlp", "interaction_gbm", "rollout", "hybrid_2"} <= set(runs)
    names = [set(client.get_run(r["run_id"]).data.metrics) for r in runs.values()]
    assert all(n == names[0] for n in names) and {"gap_closed", "p_s", "mcnemar_p",
                                                  "online_time_ms"} <= names[0]
    trained = json.loads((results / "selectors/v6_r4/N4/interaction_gbm.mlflow.json").read_text())
    assert trained["registered_name"] == "safeinit-v6_r4-N4-interaction_gbm"
    scene = tiny_run / "scene.json"
    starts = [[12.5, -1.3, -2.9], [-2.0, -9.5, 1.4], [-11.2, 3.0, -0.3], [-1.7, 14.3, -1.8]]
    scene.write_text(json.dumps({"starts": starts, "goals": [[-12, 0], [0, 12], [12, 0], [0, -12]],
                                 "fixed": [False, False, True, False]}))
    command = [sys.executable, "-m", "safeinit.cli.choose", "--scene", str(scene), "--model",
               trained["registered_name"], "--alias", "newest", "--tracking-uri", uri,
               "--candidates", "4"]
    env = dict(os.environ, MLFLOW_DISABLE_TELEMETRY="true")
    done = subprocess.run(command, capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    out = json.loads(done.stdout)
    assert out["model"] == f"models:/{trained['registered_name']}/{trained['model_version']}"
    assert out["chosen"] == max(range(4), key=lambda k: out["scores"][k])
    assert out["chosen_starts"][2] == starts[2]
    bad = subprocess.run(command[:-2] + ["--alias", "no-such-alias"], capture_output=True,
                         text=True, env=env, timeout=300)
    assert bad.returncode == 2 and "alias 'no-such-alias' not found" in bad.stderr
    # every registered selector of every kind (set_net included) chooses through the command,
    # from the registry and from its files, and refuses a scene outside the training arena
    from safeinit.cli.choose import main as choose

    registered = sorted(m.name for m in client.search_registered_models())
    assert {f"safeinit-v6_r4-N4-{k}" for k in ("paper_mlp", "interaction_gbm", "set_net", "mlp",
                                                "logistic", "gbm")} <= set(registered)
    for name in (n for n in registered if "-N4-" in n):
        assert choose(["--scene", str(scene), "--model", name, "--tracking-uri", uri,
                       "--candidates", "3"]) == 0, name
        # its logged model holds an input example: two feature rows under the signature's names
        version = client.get_model_version_by_alias(name, "newest")
        local = Path(mlflow.artifacts.download_artifacts(
            artifact_uri=client.get_model_version_download_uri(name, version.version),
            tracking_uri=uri, dst_path=str(tmp_path / name)))
        example = json.loads((local / "input_example.json").read_text())
        signature = mlflow.models.Model.load(str(local / "MLmodel")).signature
        assert example["columns"] == signature.inputs.input_names() and len(example["data"]) == 2, name
    far = tiny_run / "far.json"
    far.write_text(json.dumps({"starts": [[1e5, 0, 0], *starts[1:]],
                               "goals": [[-12, 0], [0, 12], [12, 0], [0, -12]]}))
    assert choose(["--scene", str(far), "--model", "safeinit-v6_r4-N4-interaction_gbm",
                   "--tracking-uri", uri]) == 2
    folder = results / "selectors" / "v6_r4" / "N4"
    for model in sorted(folder.glob("*.[ps][tk]*")):
        assert choose(["--scene", str(scene), "--model-file", str(model), "--report",
                       str(folder / f"{model.stem}.json"), "--candidates", "3"]) == 0, model


def test_a_selector_added_to_the_config_is_scored_and_nothing_else_reruns(tiny_run, tmp_path):
    """`nearest` (a registered, untrained selector) named in selectors.learned: only the
    selectors' scoring reruns for its table, and the table gains its rows."""
    # the run and Snakemake's records of it (the params each output was made with)
    shutil.copytree(tiny_run, tmp_path, symlinks=True, dirs_exist_ok=True,
                    ignore=shutil.ignore_patterns("locks", "incomplete", "shadow"))
    config = tiny_config()
    config["selectors"]["learned"] = list(config["selectors"].get(
        "learned", ["paper_mlp", "mlp", "logistic", "gbm", "interaction_gbm", "set_net"])) + [
        "nearest"]
    write_config(tmp_path, config)
    table = "results/tables/v6_r4_selectors.csv"
    rules = {rule for rule, _ in planned(tmp_path)}
    assert "score_selectors" in rules
    costly = {r for r in rules if r.startswith(("value_grid", "data_shard", "scene_shard", "train",
                                                "evaluate_cells"))}
    assert not costly, costly  # nothing is simulated or trained again
    snakemake(tmp_path, table)
    rows = pd.read_csv(tmp_path / table)
    before = pd.read_csv(tiny_run / table)
    assert set(rows["selector"]) == set(before["selector"]) | {"nearest"}
    same = rows[rows["selector"] != "nearest"].reset_index(drop=True)
    pd.testing.assert_frame_equal(same, before.reset_index(drop=True))


def test_set_net_learns_from_the_shards_and_off_retrains_only_itself(tiny_run, tmp_path):
    """selectors.set_net.training_runs and augment (on by default): the per-N set_net's job
    reads its N's training shards, and its report counts the runs and the mirror images it
    learned from; turned off, only the per-N set_net (and what scores it) is planned, nothing is
    simulated, and it learns from its scenes alone."""
    config = tiny_config()
    runs = config["data"]["runs"]["4"]
    report = json.loads((tiny_run / "results/selectors/v6_r4/N4/set_net.json").read_text())
    assert report["dataset"]["training_runs"] == runs
    assert report["dataset"]["train_rows"] == 2 * (
        report["dataset"]["train_scenes"] * report["dataset"]["candidates_per_scene"] + runs)
    assert report["augment"] == ["mirror"]

    shutil.copytree(tiny_run, tmp_path, symlinks=True, dirs_exist_ok=True,
                    ignore=shutil.ignore_patterns("locks", "incomplete", "shadow"))
    config["selectors"]["set_net"].update(training_runs=False, augment=[])
    write_config(tmp_path, config)
    plan = planned(tmp_path)
    trained = {f for rule, f in plan if rule.startswith("train")}
    assert trained == {f"results/selectors/v6_r4/N{n}/set_net{suffix}"
                       for n in config["n_vehicles"] for suffix in (".pt", ".json")}, trained
    assert not {rule for rule, _ in plan if rule.startswith(("value_grid", "data_shard",
                                                             "scene_shard", "evaluate_cells"))}
    snakemake(tmp_path, "results/selectors/v6_r4/N4/set_net.json")
    alone = json.loads((tmp_path / "results/selectors/v6_r4/N4/set_net.json").read_text())
    assert "training_runs" not in alone["dataset"] and "augment" not in alone
    assert alone["dataset"]["train_scenes"] == report["dataset"]["train_scenes"]


def test_set_net_any_is_trained_once_and_scored_on_every_cell_and_zero_shot(tiny_run):
    """config/ci.yaml's any_n: one set_net_any trained on the scenes of N = 3 and 4, scored on
    their evaluation cells beside the per-N selectors and on zero-shot cells of N = 5 (simulated
    there, no per-N selector); the per-N rows are those of the selector table."""
    tables = tiny_run / "results" / "tables"
    df = pd.read_csv(tables / "v6_r4_any_n.csv", dtype={"n_vehicles": str, "n_fixed": str})
    cells = df[df["n_fixed"] != "all"]
    assert sorted(set(cells["n_vehicles"])) == ["3", "4", "5"]
    assert len(cells[cells["n_vehicles"] == "5"]) == 5 * 3  # set_net_any, random, rollout
    assert set(cells.loc[cells["zero_shot"], "selector"]) == {"set_net_any", "random", "rollout"}
    assert set(cells.loc[~cells["zero_shot"], "selector"]) == {
        "set_net_any", "set_net", "paper_mlp", "interaction_gbm", "random", "rollout"}
    selectors = pd.read_csv(tables / "v6_r4_selectors.csv", dtype={"n_vehicles": str,
                                                                   "n_fixed": str})
    key = ["selector", "n_vehicles", "n_fixed"]
    mine = cells[~cells["zero_shot"] & cells["selector"].isin(["set_net", "random", "rollout"])]
    mine = mine.set_index(key)
    theirs = selectors.set_index(key).loc[mine.index]
    pd.testing.assert_frame_equal(mine[["p_s", "violations_per_run", "gap_closed"]],
                                  theirs[["p_s", "violations_per_run", "gap_closed"]])
    report = yaml.safe_load((tiny_run / "results/selectors/v6_r4/set_net_any.json").read_text())
    assert report["train_n"] == [3, 4] and report["n_vehicles"] is None
    assert report["feature_map"]["scene_scale"] is True
    # with the training shards' runs of both N (data.runs) and the mirror images of every row
    assert report["training_runs_n"] == [3, 4] and report["augment"] == ["mirror"]
    for n, runs in (("3", 200), ("4", 300)):
        dataset = report["per_n"][n]["dataset"]
        assert dataset["training_runs"] == runs
        assert dataset["train_rows"] == 2 * (dataset["train_scenes"] * 4 + runs)
    timing = pd.read_csv(tables / "v6_r4_any_n_online_timing.csv")
    assert len(timing) == 3 + 4 + 5 and (timing["online_ms"] > 0).all()
    assert (tiny_run / "results" / "figures" / "any_n_closure.png").stat().st_size > 10_000
    # registered once per setting; the online call takes a scene of an N it never saw, from the
    # registry and from its files, and refuses one beyond twice its largest training N
    import json

    import mlflow

    from safeinit.cli.choose import main as choose

    info = json.loads((tiny_run / "results/selectors/v6_r4/set_net_any.mlflow.json").read_text())
    assert info["registered_name"] == "safeinit-v6_r4-set_net_any" and info["model_version"] >= 1
    uri = f"sqlite:///{tiny_run}/results/mlflow/mlflow.db"
    client = mlflow.MlflowClient(tracking_uri=uri, registry_uri=uri)
    description = client.get_registered_model(info["registered_name"]).description
    assert "scenes of N = 3, 4 and the training runs of N = 3, 4, with their mirror images" \
        in description
    angles = np.arange(5) * 2 * np.pi / 5
    starts = [[14 * np.cos(a), 14 * np.sin(a), a + np.pi] for a in angles]
    scene = tiny_run / "scene5.json"
    scene.write_text(json.dumps({"starts": starts, "goals": [[-x, -y] for x, y, _ in starts]}))
    model = tiny_run / "results/selectors/v6_r4/set_net_any"
    for source in (["--model", info["registered_name"], "--tracking-uri", uri],
                   ["--model-file", f"{model}.pt", "--report", f"{model}.json"]):
        assert choose(["--scene", str(scene), *source, "--candidates", "3"]) == 0, source
    angles = np.arange(9) * 2 * np.pi / 9
    starts = [[22 * np.cos(a), 22 * np.sin(a), a + np.pi] for a in angles]
    scene.write_text(json.dumps({"starts": starts, "goals": [[-x, -y] for x, y, _ in starts]}))
    assert choose(["--scene", str(scene), "--model", info["registered_name"], "--tracking-uri",
                   uri]) == 2


# The robust experiment's rules (workflow/rules/robust.smk, config/robust.yaml) on the tiny run
ROBUST = {"levels": ["none", "high"], "mc_draws": 2, "three_vehicle_runs": 150}


def test_the_robust_section_adds_its_jobs_and_agrees_with_the_nominal_experiment(tiny_run,
                                                                                 tmp_path):
    shutil.copytree(tiny_run, tmp_path, symlinks=True, dirs_exist_ok=True,
                    ignore=shutil.ignore_patterns("locks", "incomplete", "shadow"))
    config = tiny_config()
    config["robust"] = ROBUST
    write_config(tmp_path, config)
    rules = {rule for rule, _ in planned(tmp_path)}
    assert rules and all(r.startswith("robust_") or r == "all" for r in rules), rules
    snakemake(tmp_path)
    assert planned(tmp_path) == set()  # a finished run plans nothing
    tables = tmp_path / "results" / "tables"
    df = pd.read_csv(tables / "robust_selectors.csv", dtype={"n_vehicles": str, "n_fixed": str})
    cells = df[df["n_vehicles"] != "all"]
    names = ["paper_mlp", "paper_mlp_nominal", "interaction_gbm", "interaction_gbm_nominal",
             "set_net", "set_net_nominal", "random", "nominal_rollout", "mc_rollout_2",
             "hybrid_2", "hybrid_3"]
    assert list(dict.fromkeys(df["selector"])) == names
    assert list(dict.fromkeys(df["level"])) == ["none", "high"]
    assert len(cells) == 2 * (3 + 4) * len(names)  # levels x cells (N = 3, 4) x selectors
    # the nominal world: the nominal experiment's outcomes, rollout and selectors
    nominal = pd.read_csv(tables / "v6_r4_selectors.csv", dtype={"n_vehicles": str,
                                                                 "n_fixed": str})
    nominal = nominal[nominal["n_vehicles"] != "all"].set_index(["selector", "n_vehicles",
                                                                 "n_fixed"]).sort_index()
    key = ["selector", "n_vehicles", "n_fixed"]
    none = cells[cells["level"] == "none"].set_index(key).sort_index()
    for mine, theirs in (("nominal_rollout", "rollout"), ("mc_rollout_2", "rollout"),
                         ("set_net", "set_net"), ("set_net_nominal", "set_net"),
                         ("random", "random"), ("hybrid_2", "hybrid_2")):
        left = none.loc[mine, ["p_s", "violations_per_run", "expected_random_p_s"]]
        right = nominal.loc[theirs, ["p_s", "violations_per_run", "expected_random_p_s"]]
        pd.testing.assert_frame_equal(left, right, check_names=False)
    # the high world: its own outcomes and its own selectors
    high = cells[cells["level"] == "high"].set_index(key).sort_index()
    assert (high.loc["random", "expected_random_p_s"]
            != none.loc["random", "expected_random_p_s"]).any()
    trained_there = tmp_path / "results" / "robust" / "high" / "selectors" / "v6_r4" / "N4"
    assert (trained_there / "set_net.json").exists()
    assert (trained_there / "paper_mlp.json").exists()
    timing = pd.read_csv(tables / "robust_online_timing.csv")
    mean = timing.groupby(["level", "selector"])["online_time_s"].mean()
    assert mean[("high", "mc_rollout_2")] > mean[("high", "nominal_rollout")] > 0
    grid = pd.read_csv(tables / "robust_grid.csv", dtype={"n_vehicles": str})
    assert set(grid["grid"]) == {"nominal", "robust"}
    pooled = grid[grid["n_vehicles"] == "all"]
    assert len(pooled) == 2 * 2
    assert (pooled[pooled["grid"] == "nominal"]["violations_ratio"] == 1).all()
    check = pd.read_csv(tables / "robust_three_vehicle_check.csv")
    assert sorted(zip(check["level"], check["grid"])) == sorted(
        (lv, g) for lv in ("none", "high") for g in ("nominal", "robust"))
    assert (tmp_path / "results" / "figures" / "robust_levels.png").stat().st_size > 10_000


# Recovery (issue 24.1-2): damage -> `verify --repair` -> run -> the same tables, verify clean.
# One copy of the shared run takes every damage whose rebuild is cheap; the grid (everything is
# built from it) is checked by the plan its repair leaves.

def _copy_run(tiny_run, work):
    shutil.copytree(tiny_run, work, symlinks=True, copy_function=shutil.copy2,
                    ignore=shutil.ignore_patterns("locks", "incomplete", "shadow"))
    return work


def _damage_silently(path, damage):
    """Damage ``path`` in place, its time stamp kept: Snakemake sees nothing."""
    stat = path.stat()
    path.write_bytes(damage(path.read_bytes()))
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))


def _verify(*args):
    cmd = [sys.executable, "-m", "safeinit.pipeline.verify", *map(str, args)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300)


def _flip(position):
    return lambda data: data[:position] + bytes([data[position] ^ 0x10]) + data[position + 1:]


REPAIRED_DAMAGES = {  # kind: (file under results/, damage); all of N = 3, the cheaper rebuild
    "shard": ("data/v6_r4/N3/shard001.parquet", lambda b: b[:len(b) // 2]),
    "model": ("models/v6_r4/N3/mlp.pt", _flip(-100)),
    "selector": ("selectors/v6_r4/N3/set_net.pt", _flip(-100)),
    "scene shard": ("scenes/v6_r4/N3/scenes000.npz", _flip(-300)),
    "evaluation cell": ("evaluation/v6_r4/N3/fixed1.npz", _flip(-300)),
    "study part": ("protocol_study/v6_r4/region.csv", None),  # one number edited, below
    "metrics JSON": ("l_sweep/v6_r4/N3.json", lambda b: b.replace(b'"L": 4', b'"L": 5', 1)),
    "store": ("mlflow/mlflow.db", lambda b: b[:len(b) // 3]),
}


def _edit_one_number(data):
    """The first decimal number after the header of a CSV, its last digit changed."""
    header, _, body = data.partition(b"\n")
    for k in range(len(body) - 1):
        if body[k:k + 1] == b"." and body[k + 1:k + 2].isdigit():
            end = k + 1
            while body[end + 1:end + 2].isdigit():
                end += 1
            digit = body[end:end + 1]
            return header + b"\n" + body[:end] + (b"1" if digit != b"1" else b"2") + body[end + 1:]
    raise AssertionError("no decimal number in the table")


def test_repair_of_every_damaged_kind_rebuilds_the_same_tables(tiny_run, tmp_path):
    from safeinit.pipeline.reproduce import compare_tables

    work = _copy_run(tiny_run, tmp_path / "work")
    results = work / "results"
    damaged = set()
    for kind, (name, damage) in REPAIRED_DAMAGES.items():
        path = results / name
        assert path.is_file(), kind
        _damage_silently(path, damage or _edit_one_number)
        damaged.add(str(path))
    assert planned(work) == set()  # Snakemake sees no damage: the reason for the remedy
    # found from the output folder and from a folder above it, every kind
    for where in (results, work):
        found = _verify(where)
        assert found.returncode == 1, found.stdout + found.stderr
        listed = {line.split()[1].rstrip(":") for line in found.stdout.splitlines()
                  if line.startswith("DAMAGED")}
        assert listed == damaged
    (results / "x.json").write_text("{}")  # not the pipeline's: never deleted
    repaired = _verify(work, "--repair")
    assert repaired.returncode == 0, repaired.stdout + repaired.stderr
    assert (results / "x.json").exists() and (results / "value_grids/v6_r4.npz").exists()
    snakemake(work)
    assert compare_tables(results / "tables", tiny_run / "results" / "tables") == []
    clean = _verify(work)
    assert clean.returncode == 0 and "none damaged" in clean.stdout, clean.stdout + clean.stderr
    assert planned(work) == set()


def test_a_damaged_grid_is_found_repaired_and_plans_every_job_built_from_it(tiny_run, tmp_path):
    """A flipped byte in the value grid, its time stamp kept: Snakemake plans nothing, verify
    finds and deletes it, and then every job built from the grid is planned (issue 24.1); the
    grid's own job rebuilds it to the same arrays, so the rebuild of the rest is the run every
    other check of this module reads (its tables are the expected ones)."""
    work = _copy_run(tiny_run, tmp_path / "work")
    grid = work / "results/value_grids/v6_r4.npz"
    _damage_silently(grid, _flip(-1000))
    assert planned(work) == set()  # "Nothing to be done" (issue 24.1)
    assert _verify(work / "results", "--repair").returncode == 0
    assert not grid.exists()
    everything = {key for key in summary(work) if key[0] not in ("mlflow_store",)}
    assert planned(work) == everything  # every job but the store's creation
    snakemake(work, "results/value_grids/v6_r4.npz")
    # the same arrays bit for bit and the same metadata but the solve's wall time (the archive's
    # bytes hold its members' time stamps)
    with np.load(grid) as rebuilt, np.load(tiny_run / "results/value_grids/v6_r4.npz") as built:
        assert sorted(rebuilt.files) == sorted(built.files)
        for name in set(built.files) - {"metadata"}:
            assert rebuilt[name].tobytes() == built[name].tobytes(), name
        rebuilt_meta, built_meta = (json.loads(str(g["metadata"])) for g in (rebuilt, built))
    assert rebuilt_meta.keys() == built_meta.keys()
    assert rebuilt_meta.pop("wall_time_s") > 0
    assert rebuilt_meta == {k: v for k, v in built_meta.items() if k != "wall_time_s"}


def test_a_hot_journal_of_a_killed_writer_is_no_damage_and_tracking_resumes(tiny_run, tmp_path):
    """A writer of the store killed mid-transaction (SIGKILL) leaves ``mlflow.db-journal``: verify
    rolls it back and calls the store intact; the tracking job rebuilt after a repair finds its
    logged runs again (the history is kept: no run added)."""
    import sqlite3

    work = _copy_run(tiny_run, tmp_path / "work")
    database = work / "results" / "mlflow" / "mlflow.db"
    code = ("import os, signal, sqlite3, sys\n"
            "c = sqlite3.connect(sys.argv[1], isolation_level=None)\n"
            "c.execute('PRAGMA cache_size=1'); c.execute('BEGIN IMMEDIATE')\n"
            "c.execute(\"UPDATE runs SET name = name || 'x'\")\n"
            "os.kill(os.getpid(), signal.SIGKILL)\n")
    assert subprocess.run([sys.executable, "-c", code, str(database)]).returncode == -9
    assert Path(f"{database}-journal").stat().st_size > 0

    def runs():
        with sqlite3.connect(database) as connection:
            return connection.execute("select count(*), count(distinct name) from runs").fetchone()

    clean = _verify(work)
    assert clean.returncode == 0, clean.stdout + clean.stderr
    before = runs()
    record = work / "results/models/v6_r4/N4/mlp.mlflow.json"
    record.unlink()  # a tracking output lost: its job reruns against the intact store
    assert _verify(work).returncode == 1
    assert _verify(work, "--repair").returncode == 0
    snakemake(work)
    assert record.is_file() and runs() == before
    assert _verify(work).returncode == 0
