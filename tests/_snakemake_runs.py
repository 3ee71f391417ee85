"""Helpers of the tests that start Snakemake in its own process group, kill it and resume it.

Measured (snakemake 9.27): SIGINT or SIGTERM to the main process makes it start no new job, wait
for the running ones and exit with status 1; no job process outlives it. SIGKILL of the main
process alone leaves its jobs running (they keep writing, MLflow included): kill the whole
process group instead (``kill -9 -PGID``), which is what :func:`kill_at_every_stage` does.
"""

import os
import signal
import subprocess
import time
from pathlib import Path

from conftest import REPO, SNAKEMAKE  # noqa: E402


def start(workdir, *args):
    """``snakemake --cores 2`` on ``workdir/config.yaml`` in its own process group, its output in
    ``workdir/snakemake.<ns>.log``."""
    cmd = [str(SNAKEMAKE), "-s", str(REPO / "Snakefile"), "-d", str(workdir), "--configfile",
           str(Path(workdir) / "config.yaml"), "--cores", "2", *args]
    log = open(Path(workdir) / f"snakemake.{time.time_ns()}.log", "w")
    # SIGINT back to its default: a shell that starts a job with `&` hands it SIGINT ignored, and
    # Python then installs no KeyboardInterrupt handler; the tests measure Snakemake, not that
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
    """True once ``condition()`` holds, False if ``proc`` ends first."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        if proc.poll() is not None:
            return False
        time.sleep(0.1)
    raise AssertionError("stage not reached in time")


def finish(workdir, *args):
    """Run Snakemake on ``workdir`` to the end; its log's tail in the message if it fails."""
    proc = start(workdir, *args)
    assert proc.wait(timeout=1800) == 0, \
        sorted(Path(workdir).glob("snakemake.*.log"))[-1].read_text()[-4000:]


def kill_stages(results):
    """``{stage: (reached?, seconds to wait before the kill)}`` of a run writing to ``results``:
    during the store's creation, data generation, training, and while ``track_setting`` has a
    run under way (RUNNING in the store) after at least one was logged."""
    track_log = results / "logs" / "track_setting" / "v6_r4.log"
    return {
        # mlflow is imported in ~2 s, then the schema migration runs
        "mlflow_store": (lambda: (results / "logs" / "mlflow_store.log").exists(), 3.0),
        "data_shard": (lambda: any((results / "logs").rglob("data/**/*.log")), 0.5),
        "train": (lambda: any((results / "logs").rglob("train/**/*.log")), 0.5),
        "track_setting": (lambda: track_log.exists() and "logged run" in track_log.read_text()
                          and running_runs(results / "mlflow" / "mlflow.db") > 0, 0.0),
    }


def kill_at_every_stage(workdir, after_kill=lambda stage: None):
    """Build ``workdir``'s run, killed with SIGKILL (the whole process group, at once) at every
    stage of :func:`kill_stages` that it reaches and resumed (``--unlock``, then
    ``--rerun-incomplete``) to the end. ``after_kill(stage)`` runs after each kill, before the
    resume. Returns the stages killed, in order."""
    killed = []
    for stage, (reached, delay) in kill_stages(Path(workdir) / "results").items():
        proc = start(workdir, "--rerun-incomplete")
        if wait_for(reached, proc):
            time.sleep(delay)
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=60)
            killed.append(stage)
            after_kill(stage)
        else:
            assert proc.returncode == 0
        assert not group_alive(proc.pid), f"a job outlived the kill at {stage}"
        finish(workdir, "--unlock")
    finish(workdir, "--rerun-incomplete")
    return killed
