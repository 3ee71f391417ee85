"""Interrupting the workflow: what Snakemake 9 does on SIGINT / SIGTERM to its main process, and
kill-and-resume at every stage without duplicate MLflow runs or versions.

Measured (snakemake 9.27): SIGINT or SIGTERM to the main process makes it start no new job, wait
for the running ones and exit with status 1; no job process outlives it. SIGKILL of the main
process alone leaves its jobs running (they keep writing, MLflow included): kill the whole
process group instead (``kill -9 -PGID``), which is what the resume test does at every stage.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from conftest import REPO, SNAKEMAKE  # noqa: E402

pytestmark = pytest.mark.slow


def tiny_config(workdir):
    from safeinit.pipeline.config import read_config_file

    config = read_config_file(REPO / "config" / "ci.yaml")  # resolves its `base:`
    config["output_dir"] = "results"
    config["mlflow"]["tracking_uri"] = "sqlite:///results/mlflow/mlflow.db"
    # the studies log nothing to MLflow, and the selectors' and any-N runs are logged as the
    # models' are (tracking.log_training_run, one job per setting): off, so that each resumed
    # run is shorter
    config.update(protocol_study=None, three_vehicle_check=None, l_sweep=None, selectors=None,
                  any_n=None)
    (Path(workdir) / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=False))


def start(workdir, *args):
    cmd = [str(SNAKEMAKE), "-s", str(REPO / "Snakefile"), "-d", str(workdir), "--configfile",
           str(Path(workdir) / "config.yaml"), "--cores", "2", *args]
    log = open(Path(workdir) / f"snakemake.{time.time_ns()}.log", "w")
    # SIGINT back to its default: a shell that starts a job with `&` hands it SIGINT ignored, and
    # Python then installs no KeyboardInterrupt handler; the test measures Snakemake, not that
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
                            env=dict(os.environ, MLFLOW_DISABLE_TELEMETRY="true"),
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def group_alive(pgid, grace=10.0):
    """Whether a process of group ``pgid`` still runs ``grace`` seconds from now (killed
    processes linger as zombies until their new parent reaps them)."""
    deadline = time.monotonic() + grace
    while True:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return False
        if time.monotonic() > deadline:
            return True
        time.sleep(0.1)


def running_runs(database):
    """Runs in status RUNNING, read straight from the sqlite store (read-only)."""
    import sqlite3

    if not database.is_file():
        return 0
    try:
        with sqlite3.connect(f"file:{database}?mode=ro", uri=True, timeout=1) as db:
            return db.execute("select count(*) from runs where status = 'RUNNING'").fetchone()[0]
    except sqlite3.Error:
        return 0


def wait_for(condition, proc, timeout=900):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        if proc.poll() is not None:
            return False
        time.sleep(0.1)
    raise AssertionError("stage not reached in time")


def finish(workdir, *args):
    proc = start(workdir, *args)
    assert proc.wait(timeout=1800) == 0, sorted(Path(workdir).glob("snakemake.*.log"))[-1].read_text()[-4000:]


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_to_snakemake_leaves_no_job_running(tmp_path, signum):
    tiny_config(tmp_path)
    proc = start(tmp_path)
    logs = tmp_path / "results" / "logs" / "data"
    reached = wait_for(lambda: logs.exists() and any(logs.rglob("*.log")), proc)
    assert reached, "snakemake ended before data generation"
    time.sleep(1.0)
    jobs = subprocess.run(["pgrep", "-g", str(proc.pid)], capture_output=True, text=True).stdout.split()
    assert len(jobs) >= 2, "no job was running"  # snakemake and at least one job
    os.kill(proc.pid, signum)  # the main process only, as `kill -INT PID` / `kill -TERM PID`
    assert proc.wait(timeout=300) != 0
    assert not group_alive(proc.pid), "a job outlived snakemake"


def test_kill_and_resume_at_every_stage_leaves_one_run_per_key(tmp_path):
    tiny_config(tmp_path)
    results = tmp_path / "results"
    track_log = results / "logs" / "track_setting" / "v6_r4.log"
    stages = {  # stage: (reached?, seconds to wait before the kill)
        # mlflow is imported in ~2 s, then the schema migration runs
        "mlflow_store": (lambda: (results / "logs" / "mlflow_store.log").exists(), 3.0),
        "data_shard": (lambda: any((results / "logs").rglob("data/**/*.log")), 0.5),
        "train": (lambda: any((results / "logs").rglob("train/**/*.log")), 0.5),
        # a run is under way (RUNNING in the store), after at least one was logged
        "track_setting": (lambda: track_log.exists() and "logged run" in track_log.read_text()
                          and running_runs(results / "mlflow" / "mlflow.db") > 0, 0.0),
    }
    killed = []
    for name, (reached, delay) in stages.items():
        proc = start(tmp_path, "--rerun-incomplete")
        if wait_for(reached, proc):
            time.sleep(delay)
            os.killpg(proc.pid, signal.SIGKILL)  # everything, at once
            proc.wait(timeout=60)
            killed.append(name)
        else:
            assert proc.returncode == 0
        assert not group_alive(proc.pid)
        finish(tmp_path, "--unlock")
    finish(tmp_path, "--rerun-incomplete")
    assert "track_setting" in killed and "train" in killed, killed

    import mlflow

    uri = f"sqlite:///{results}/mlflow/mlflow.db"
    client = mlflow.MlflowClient(tracking_uri=uri, registry_uri=uri)
    experiment = client.get_experiment_by_name("safeinit-ci")
    runs = client.search_runs([experiment.experiment_id], run_view_type=mlflow.entities.ViewType.ALL)
    statuses = [r.info.status for r in runs]
    assert "RUNNING" not in statuses
    assert "KILLED" in statuses  # the run the kill interrupted, found again by its key
    finished = [r for r in runs if r.info.status == "FINISHED"
                and r.info.lifecycle_stage == "active"]
    keys = [r.data.tags["safeinit.run_key"] for r in finished]
    assert len(keys) == len(set(keys)), "two finished runs of one key"
    names = sorted(r.data.tags["mlflow.runName"] for r in finished)
    # the last complete pass logged (or reused) exactly one run per (N, model) and per N
    # (the models' and the evaluations' run files; the selectors' runs are counted by key above)
    current = [r for r in finished if r.info.run_id in
               {yaml.safe_load(p.read_text())["run_id"] for p in results.rglob("*mlflow.json")
                if "selectors" not in p.relative_to(results).parts}]
    assert len(current) == 2 * 3 + 2, names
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
