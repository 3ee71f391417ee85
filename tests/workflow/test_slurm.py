"""The CI configuration through a real one-node SLURM cluster, with the README's command.

The fixture ``slurm_cluster`` installs Debian's ``slurm-wlm`` and ``munge`` when they are missing
(``apt-get``, needs root), starts ``munged``, ``slurmctld`` and ``slurmd`` in the foreground, each
in its own process group, listening on 127.0.0.1 only and with every key, state, spool, pid and
log file in a temporary directory, and stops all of them (after cancelling any job left) when the
module's tests end, also on failure. The one file outside that directory is the configuration
itself, at SLURM's default path ``/etc/slurm/slurm.conf``: the plugin's job step drops
``SLURM_CONF`` from the environment of its nested ``srun``, which then reads the default path
(as on a real cluster). The fixture writes it only where no other ``slurm.conf`` exists (one of
its own, left by a killed run, is replaced) and removes it at the end. The cluster has no
accounting (no slurmdbd), one node with this machine's CPUs and a partition ``normal``, the name
``profiles/slurm`` uses.

The test runs ``snakemake --workflow-profile profiles/slurm --configfile config/ci.yaml`` (the
README's command; the profile is used unchanged), then checks that the tables reproduce
``tests/expected/ci_tables/`` and that exactly the compute rules went to SLURM (from SLURM's own
job records, whose comment names the rule) while the MLflow, table and figure rules ran locally.
"""

import collections
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from _procs import stop_process_group
from safeinit.pipeline.reproduce import compare_tables

from conftest import REPO, SNAKEMAKE  # noqa: E402
DAEMONS = ("munged", "slurmctld", "slurmd")
SYSTEM_CONF = Path("/etc/slurm/slurm.conf")
CONF_MARK = "# written by safeinit tests/workflow/test_slurm.py (removed when the test ends)"
# Rules the profile submits to SLURM; every other rule of the workflow is a localrule.
# (config/ci.yaml has N = 3, 4: one evaluation rule per N, evaluate_cells_N<n>)
REMOTE_RULES = {"value_grid", "data_shard", "train_mlp", "train_logistic", "train_gbm",
                "evaluate_cells_N3", "evaluate_cells_N4", "protocol_study_part", "three_vehicle_check",
                "l_sweep_cells",
                "train_selector_paper_mlp", "train_selector_interaction_gbm",
                "train_selector_set_net", "scene_shard", "score_selectors",
                "train_set_net_any", "zero_shot_cells_N5", "any_n_table"}
LOCAL_RULES = {"all", "mlflow_store", "track_setting", "tables", "report_table",
               "report_table_cells", "report_table_selectors",
               "fig_value_grid", "fig_success", "figures_n",
               "fig_selector_closure",
               "protocol_study", "fig_protocol_study", "l_sweep_table",
               "any_n_figure", "track_set_net_any"}

pytestmark = pytest.mark.slow


def _ensure_installed():
    """Install slurm-wlm and munge with apt-get when a daemon binary is missing."""
    if all(shutil.which(name) for name in DAEMONS + ("sbatch", "squeue", "mungekey")):
        return
    if os.geteuid() != 0:
        pytest.skip("slurm-wlm/munge missing and not root: cannot apt-get install them")
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    lock = ["-o", "DPkg::Lock::Timeout=300"]
    for cmd in (["apt-get", "update", "-q"],
                ["apt-get", "install", "-y", "-q", *lock, "slurm-wlm", "munge"]):
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=900)
        assert proc.returncode == 0, (f"{' '.join(cmd)} failed:\n{proc.stdout[-2000:]}\n"
                                      f"{proc.stderr[-2000:]}")


def _free_port():
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _wait_for(check, what, timeout, logs=()):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if check():
            return
        time.sleep(0.5)
    tails = "\n".join(f"--- {p}:\n{Path(p).read_text()[-2000:]}" for p in logs if Path(p).exists())
    raise AssertionError(f"{what} not ready after {timeout} s\n{tails}")


def _mem_total_mb():
    for line in Path("/proc/meminfo").read_text().splitlines():
        if line.startswith("MemTotal:"):
            return int(line.split()[1]) // 1024
    raise AssertionError("no MemTotal in /proc/meminfo")


def slurm_conf(root, ctld_port, slurmd_port, cpus, mem_mb):
    """A one-node, no-accounting slurm.conf bound to 127.0.0.1 with every path under ``root``."""
    return f"""\
{CONF_MARK}
ClusterName=safeinit-test
SlurmctldHost={socket.gethostname()}(127.0.0.1)
SlurmctldPort={ctld_port}
SlurmdPort={slurmd_port}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket={root}/munge/munge.sock
CommunicationParameters=NoInAddrAny,NoCtldInAddrAny
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
StateSaveLocation={root}/state
SlurmdSpoolDir={root}/spool
SlurmctldPidFile={root}/slurmctld.pid
SlurmdPidFile={root}/slurmd.pid
SlurmctldLogFile={root}/log/slurmctld.log
SlurmdLogFile={root}/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
SlurmdParameters=config_overrides
ReturnToService=2
MinJobAge=3600
NodeName=localhost NodeAddr=127.0.0.1 CPUs={cpus} RealMemory={mem_mb} State=UNKNOWN
PartitionName=normal Nodes=localhost Default=YES MaxTime=INFINITE State=UP
"""


class Cluster:
    """Daemons started by the fixture, each in its own process group."""

    def __init__(self, root):
        self.root = root
        self.env = dict(os.environ, SLURM_CONF=str(SYSTEM_CONF))
        self.procs = {}
        self.wrote_conf = False

    def start(self, name, cmd):
        log = open(self.root / "log" / f"{name}.out", "w")
        self.procs[name] = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                            env=self.env, start_new_session=True)
        log.close()

    def run(self, *cmd, timeout=30):
        return subprocess.run(cmd, capture_output=True, text=True, env=self.env, timeout=timeout)

    def alive(self, name):
        return self.procs[name].poll() is None

    def stop(self):
        """Cancel every job of this cluster, then stop the daemons in reverse start order."""
        if self.procs.get("slurmctld") and self.alive("slurmctld"):
            self.run("scancel", "--full", "--user", "root")
            try:
                _wait_for(lambda: not self.run("squeue", "-h", "-t", "RUNNING,PENDING,COMPLETING")
                          .stdout.strip(), "job cancellation", 30)
            except AssertionError:
                pass  # the daemons are stopped regardless
        for name in reversed(list(self.procs)):
            stop_process_group(self.procs[name])
        if self.wrote_conf:
            SYSTEM_CONF.unlink(missing_ok=True)
        still = [name for name, proc in self.procs.items() if proc.poll() is None]
        assert not still, f"daemons still running: {still}"


@pytest.fixture(scope="module")
def slurm_cluster(tmp_path_factory):
    _ensure_installed()
    if os.geteuid() != 0:
        pytest.skip("slurmd must run as root to start jobs")
    root = tmp_path_factory.mktemp("slurm")
    for sub in ("munge", "state", "spool", "log"):
        (root / sub).mkdir(mode=0o700)
    cluster = Cluster(root)
    try:
        key = root / "munge" / "munge.key"
        proc = cluster.run("mungekey", "--create", f"--keyfile={key}")
        assert proc.returncode == 0, proc.stderr
        sock = root / "munge" / "munge.sock"
        cluster.start("munged", ["munged", "--foreground", "--force", f"--socket={sock}",
                                 f"--key-file={key}", f"--log-file={root}/log/munged.log",
                                 f"--pid-file={root}/munge/munged.pid",
                                 f"--seed-file={root}/munge/munged.seed"])

        def munge_works():
            enc = cluster.run("munge", "-n", "-S", str(sock))
            return enc.returncode == 0 and subprocess.run(
                ["unmunge", "-S", str(sock)], input=enc.stdout, capture_output=True,
                text=True).returncode == 0

        _wait_for(munge_works, "munged", 20, [root / "log" / "munged.out"])
        if SYSTEM_CONF.exists() and CONF_MARK not in SYSTEM_CONF.read_text():
            pytest.skip(f"{SYSTEM_CONF} exists (a configured SLURM): not replacing it")
        SYSTEM_CONF.parent.mkdir(parents=True, exist_ok=True)
        SYSTEM_CONF.write_text(slurm_conf(root, _free_port(), _free_port(), 2 * os.cpu_count(),
                                          _mem_total_mb()))
        cluster.wrote_conf = True
        conf = str(SYSTEM_CONF)
        cluster.start("slurmctld", ["slurmctld", "-D", "-i", "-f", conf])
        cluster.start("slurmd", ["slurmd", "-D", "-N", "localhost", "-f", conf])
        logs = [root / "log" / n
                for n in ("slurmctld.out", "slurmd.out", "slurmctld.log", "slurmd.log")]
        _wait_for(lambda: cluster.run("sinfo", "-h", "-o", "%T").stdout.strip() == "idle",
                  "slurm node", 60, logs)
        yield cluster
    finally:
        cluster.stop()


def _run_snakemake(cluster, workdir, *args, timeout=1500):
    """Snakemake in its own process group; on a timeout SIGINT (it cancels its SLURM jobs), then
    SIGKILL."""
    cmd = [str(SNAKEMAKE), "-s", str(REPO / "Snakefile"), "-d", str(workdir), *args]
    env = dict(cluster.env, MLFLOW_DISABLE_TELEMETRY="true")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=env, start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            out, _ = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            out, _ = proc.communicate()
        raise AssertionError(f"snakemake timed out after {timeout} s:\n{out[-6000:]}")
    return proc.returncode, out


def jobs_by_rule(snakemake_output):
    """``(local, remote)`` Counters of rule names from snakemake's job headers: a job run on the
    submitting node is printed as ``localrule NAME:``, a submitted one as ``rule NAME:``."""
    local, remote = collections.Counter(), collections.Counter()
    for kind, name in re.findall(r"^(localrule|rule) (\w+):$", snakemake_output, re.M):
        (local if kind == "localrule" else remote)[name] += 1
    return local, remote


def test_jobs_by_rule_parses_snakemake_job_headers():
    text = "rule value_grid:\n    jobid: 1\nlocalrule tables:\nlocalrule all:\nrule value_grid:\n"
    local, remote = jobs_by_rule(text)
    assert local == {"tables": 1, "all": 1} and remote == {"value_grid": 2}


def test_ci_configuration_through_slurm_reproduces_the_expected_tables(slurm_cluster, tmp_path):
    workdir = tmp_path / "run"
    workdir.mkdir()
    started = time.monotonic()
    # the profile as shipped; only the status checks come sooner (the first 2 s after a
    # submission, not the profile's 10 s, and then every 2 s, not Snakemake's 10 s: a one-node
    # test cluster answers at once, and the ~30 stages of the CI DAG would otherwise wait ~10 s
    # each)
    code, out = _run_snakemake(slurm_cluster, workdir, "--workflow-profile",
                               str(REPO / "profiles" / "slurm"), "--configfile",
                               str(REPO / "config" / "ci.yaml"),
                               "--slurm-init-seconds-before-status-checks", "2",
                               "--seconds-between-status-checks", "2")
    wall = time.monotonic() - started
    assert code == 0, f"snakemake through SLURM failed ({code}):\n{out[-8000:]}"
    print(f"\nCI configuration through SLURM: {wall:.0f} s wall time")

    problems = compare_tables(workdir / "results" / "ci" / "tables",
                              REPO / "tests" / "expected" / "ci_tables")
    assert problems == [], "\n".join(problems)

    # Which rules ran where, by snakemake's job headers ...
    local, remote = jobs_by_rule(out)
    assert set(remote) == REMOTE_RULES, remote
    assert set(local) == LOCAL_RULES, local
    submitted = re.findall(r"has been submitted with SLURM jobid (\d+)", out)
    assert len(submitted) == sum(remote.values())
    # ... and by SLURM's own records: one completed job per submitted job, the rule in its comment.
    records = slurm_cluster.run("squeue", "-h", "-t", "all", "-o", "%i|%k|%T").stdout.split()
    by_id = {line.split("|")[0]: line.split("|")[1:] for line in records}
    assert sorted(by_id) == sorted(submitted)
    assert {state for _, state in by_id.values()} == {"COMPLETED"}
    slurm_rules = collections.Counter(re.match(r"rule_(\w+?)(_wildcards_|$)", comment).group(1)
                                      for comment, _ in by_id.values())
    assert slurm_rules == remote
