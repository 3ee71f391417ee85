"""The rules' conda environment pins exactly what environment.txt pins (conda channels are not
reachable here, so the environment is checked as a file, not built)."""

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from conftest import REPO, SNAKEMAKE  # noqa: E402


def requirement_lines(text):
    return [line.strip() for line in text.splitlines()
            if line.strip() and not line.strip().startswith("#")]


def test_conda_environment_lists_exactly_environment_txt():
    env = yaml.safe_load((REPO / "workflow" / "envs" / "safeinit.yaml").read_text())
    pip = [dep["pip"] for dep in env["dependencies"] if isinstance(dep, dict) and "pip" in dep]
    assert len(pip) == 1, "workflow/envs/safeinit.yaml: expected one pip section"
    pinned = requirement_lines((REPO / "environment.txt").read_text())
    assert pip[0] == pinned, (
        "workflow/envs/safeinit.yaml differs from environment.txt; regenerate its pip list with "
        "`grep -v '^#' environment.txt | sed 's/^/      - /'`")
    assert all("==" in req for req in pip[0]), "every requirement pinned with =="
    python = [dep for dep in env["dependencies"] if isinstance(dep, str) and dep.startswith("python")]
    assert python == ["python=3.11"]


@pytest.mark.slow
@pytest.mark.parametrize("configfile", [[], ["--configfile", str(REPO / "config" / "studies.yaml")],
                                        ["--configfile", str(REPO / "config" / "robust.yaml")]],
                         ids=["config.yaml", "studies", "robust"])  # their rules exist only there
def test_snakemake_lint_is_clean(configfile):
    snakemake = SNAKEMAKE
    proc = subprocess.run([str(snakemake), "--lint", "-s", str(REPO / "Snakefile"), "-d", str(REPO),
                           *configfile], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    assert "good condition" in proc.stdout + proc.stderr
