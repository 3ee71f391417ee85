"""safeinit.pipeline.compile_kernels: every kernel compiled once, before the jobs; a warm cache is skipped."""

import json
import os
import subprocess
import sys

import pytest

from safeinit.pipeline import compile_kernels

# a job's work after the compile: simulate, score with the set network and the trees; it must
# load every kernel from the cache (numba's dispatcher stats: misses are compilations)
JOB = r"""
import json
from safeinit.pipeline.compile_kernels import compile_kernels, dispatcher_cache_counts
compile_kernels("grid_and_simulation")
compile_kernels("features_and_networks")
hits, misses = dispatcher_cache_counts()
print(json.dumps({"hits": hits, "misses": misses}))
"""


def _env(base):
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CACHE_DIR", "SAFEINIT_NUMBA_CACHE_BASE")}
    env["SAFEINIT_NUMBA_CACHE_BASE"] = str(base)
    return env


@pytest.mark.slow
def test_compiled_once_then_every_kernel_loads_from_the_cache(tmp_path):
    out = subprocess.run([sys.executable, "-m", "safeinit.pipeline.compile_kernels"], env=_env(tmp_path),
                         capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-2000:]
    [folder] = list(tmp_path.glob("numba-*"))
    record = json.loads((folder / compile_kernels.MARKER).read_text())
    assert set(record["seconds"]) == set(compile_kernels.GROUPS)
    assert record["seconds"]["grid_and_simulation"]["simulation"] > 0
    job = subprocess.run([sys.executable, "-c", JOB], env=_env(tmp_path), capture_output=True,
                         text=True, timeout=600, check=True)
    counts = json.loads(job.stdout.strip().splitlines()[-1])
    assert counts["misses"] == 0 and counts["hits"] >= 10, counts
    again = subprocess.run([sys.executable, "-m", "safeinit.pipeline.compile_kernels"], env=_env(tmp_path),
                           capture_output=True, text=True, timeout=120, check=True)
    assert "compiling" not in again.stdout + again.stderr  # a warm cache is not compiled again


def test_marker_or_switch_skips_the_compile(tmp_path, monkeypatch):
    monkeypatch.setenv("SAFEINIT_NUMBA_CACHE_BASE", str(tmp_path))
    monkeypatch.setattr(compile_kernels.subprocess, "Popen",
                        lambda *a, **k: pytest.fail("compiled although it should not"))
    monkeypatch.setattr(compile_kernels.subprocess, "run",
                        lambda *a, **k: pytest.fail("started although it should not"))
    monkeypatch.setenv(compile_kernels.SKIP_VARIABLE, "0")
    assert compile_kernels.compile_kernels_once() is None
    compile_kernels.compile_before_jobs()
    monkeypatch.delenv(compile_kernels.SKIP_VARIABLE)
    from safeinit.core.codedeps import numba_cache_dir

    marker = numba_cache_dir() / compile_kernels.MARKER
    marker.parent.mkdir(parents=True)
    marker.write_text("{}")
    assert compile_kernels.compile_kernels_once() == marker
    with pytest.raises(ValueError, match="group must be one of"):
        compile_kernels.compile_kernels("everything")


def test_the_disturbed_kernels_compile_only_for_a_config_that_uses_them(tmp_path, monkeypatch):
    """A nominal run compiles the two nominal groups; a config with a disturbance adds the
    disturbed group, and a cache whose marker lists the nominal groups compiles only that one."""
    from safeinit.core.codedeps import numba_cache_dir
    from safeinit.pipeline.config import load_config, validate_config

    config = load_config(compile_kernels.Path(__file__).resolve().parents[2] / "config.yaml")
    assert not compile_kernels.uses_disturbance(config)
    assert compile_kernels.uses_disturbance(validate_config(
        {**config, "simulation": {**config["simulation"], "disturbance": {"level": "low"}}}))
    assert compile_kernels.uses_disturbance(validate_config(
        {**config, "value_grid": {**config["value_grid"], "disturbance": {"turn_rate": 0.1}}}))

    started = []

    class Worker:
        returncode = 0

        def __init__(self, cmd, **kwargs):
            started.append(cmd[-1])

        def communicate(self):
            return json.dumps({"part": 1.0}), None

    monkeypatch.setenv("SAFEINIT_NUMBA_CACHE_BASE", str(tmp_path))
    monkeypatch.delenv(compile_kernels.SKIP_VARIABLE, raising=False)
    monkeypatch.setattr(compile_kernels.subprocess, "Popen", Worker)
    marker = compile_kernels.compile_kernels_once(log=lambda line: None)
    assert started == list(compile_kernels.GROUPS) and marker == numba_cache_dir() / compile_kernels.MARKER
    started.clear()
    compile_kernels.compile_kernels_once(log=lambda line: None)
    assert started == []  # warm
    compile_kernels.compile_kernels_once(log=lambda line: None, disturbed=True)
    assert started == [compile_kernels.DISTURBED_GROUP]
    started.clear()
    compile_kernels.compile_kernels_once(log=lambda line: None, disturbed=True)
    assert started == []
