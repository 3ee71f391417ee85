"""Interrupting the workflow: what Snakemake 9 does on SIGINT / SIGTERM to its main process.

SIGINT or SIGTERM to the main process makes it start no new job, wait for the running ones and
exit with status 1; no job process outlives it (measured with snakemake 9.27). Kill-and-resume at
every stage without duplicate MLflow runs or versions is checked on the session's tiny run, which
is built that way (``tests/workflow/test_workflow.py``, ``tests/_snakemake_runs.py``).
"""

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
import yaml

from _snakemake_runs import group_alive, start, wait_for
from conftest import REPO  # noqa: E402

pytestmark = pytest.mark.slow


def tiny_config(workdir):
    from safeinit.pipeline.config import read_config_file

    config = read_config_file(REPO / "config" / "ci.yaml")  # resolves its `base:`
    config["output_dir"] = "results"
    config["mlflow"]["tracking_uri"] = "sqlite:///results/mlflow/mlflow.db"
    # only the start of data generation is needed here: the studies, selectors and any-N off
    config.update(protocol_study=None, three_vehicle_check=None, l_sweep=None, selectors=None,
                  any_n=None)
    (Path(workdir) / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=False))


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
