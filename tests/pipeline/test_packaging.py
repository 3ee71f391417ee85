"""The package installs: its declared dependencies admit the lock file's pins and cover every
third-party import; the wheel, installed in a fresh virtual environment, runs the console
command ``safeinit`` (``--help`` and a ``choose`` from files).

The fresh environment gets the wheel and nothing else of safeinit; its declared dependencies
come from the environment that ``environment.txt`` built (the one running the tests, .ci/run's
``.venv``), added to the new environment's path by a ``.pth`` line. A full resolution from the
package index takes minutes (13 min measured here, 2 cores under load): too slow for CI, so the
test checks instead that every ``Requires-Dist`` of the installed wheel is met there.
"""

import ast
import json
import os
import re
import subprocess
import sys
import sysconfig
import tomllib
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
from packaging.requirements import Requirement

ROOT = Path(__file__).resolve().parents[2]


def declared() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    return [Requirement(r) for r in project["dependencies"]]


def pins() -> dict[str, str]:
    found = {}
    for line in (ROOT / "environment.txt").read_text(encoding="utf-8").splitlines():
        if "==" in line and not line.lstrip().startswith("#"):
            name, version = line.split("==", 1)
            found[_normal(name)] = version.strip()
    return found


def _normal(name: str) -> str:
    return name.strip().lower().replace("_", "-").replace(".", "-")


def test_every_declared_range_admits_the_lock_files_pin_and_the_installed_version():
    locked = pins()
    for requirement in declared():
        name = _normal(requirement.name)
        assert name in locked, f"{requirement} is not pinned in environment.txt"
        assert requirement.specifier.contains(locked[name], prereleases=True), \
            f"environment.txt pins {name}=={locked[name]}, outside {requirement}"
        installed = metadata.version(requirement.name)  # torch: 2.13.0+cpu
        assert requirement.specifier.contains(installed, prereleases=True), \
            f"installed {name} {installed} is outside {requirement}"


def third_party_imports() -> set[str]:
    """Top-level names of every module that a module of the package imports, other than the
    standard library and safeinit itself."""
    names = set()
    for path in (ROOT / "src" / "safeinit").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module.split(".")[0])
    return {n for n in names if n not in sys.stdlib_module_names and n not in ("safeinit",
                                                                             "__future__")}


def test_the_declared_dependencies_cover_every_third_party_import():
    provided = metadata.packages_distributions()
    wanted = {_normal(r.name) for r in declared()}
    imports = third_party_imports()
    assert {"numpy", "torch", "sklearn", "mlflow", "numba"} <= imports  # the scan sees them
    missing = {}
    for name in sorted(imports):
        distributions = {_normal(d) for d in provided.get(name, [name])}
        if not distributions & wanted:
            missing[name] = sorted(distributions)
    assert not missing, f"imported but not declared in pyproject.toml: {missing}"


def test_the_console_command_lists_and_dispatches_its_subcommands(capsys):
    from safeinit.cli.commands import SUBCOMMANDS, main

    assert main(["--help"]) == 0
    shown = capsys.readouterr().out
    assert all(name in shown for name in SUBCOMMANDS) and "usage: safeinit" in shown
    assert main(["nonsense"]) == 2
    assert "unknown subcommand 'nonsense'" in capsys.readouterr().err
    for name in SUBCOMMANDS:  # every subcommand's usage line names the console command
        with pytest.raises(SystemExit) as done:
            main([name, "--help"])
        assert done.value.code == 0
        usage = capsys.readouterr().out
        assert usage.startswith(f"usage: safeinit {name}"), usage[:80]
        flags = re.findall(r"^ +(--[\w-]+)", usage.split("options:")[-1], re.M)
        assert usage.count("(default:") >= len(flags), f"{name}: a flag shows no default"


def _tiny_selector_files(folder: Path):
    """A logistic selector of N = 3 on the paper's feature map (no value grid needed)."""
    from safeinit.models.base import logistic_baseline
    from safeinit.selection.selectors import (FeatureModelSelector, fit_selector,
                                              paper_feature_map, save_selector)
    from safeinit.sim.scenarios import ScenarioParams, draw_scenarios

    scen = draw_scenarios(np.random.default_rng(0), 3, 120, ScenarioParams())
    selector = FeatureModelSelector("logistic", logistic_baseline(C=1.0, random_state=0), paper_feature_map(
        {"reference": "midway", "heading_encoding": "cos_sin"}))
    labels = (np.arange(120) % 3 != 0).astype(int)
    report = fit_selector(selector, scen.original_states, scen.goals, labels, 0.25, 0)
    report.update(setting="v6_r4", n_vehicles=3)
    save_selector(selector, folder / "logistic.skops", report, folder / "logistic.json")
    scene = {"starts": scen.original_states[0].tolist(), "goals": scen.goals[0].tolist()}
    (folder / "scene.json").write_text(json.dumps(scene))


@pytest.mark.slow
def test_the_wheel_installs_in_a_fresh_environment_and_runs_the_command(tmp_path):
    # build from a copy: the build writes build/ and *.egg-info beside the sources
    source = tmp_path / "source"
    (source / "src").mkdir(parents=True)
    for name in ("pyproject.toml", "README.md"):
        (source / name).write_bytes((ROOT / name).read_bytes())
    subprocess.run(["cp", "-r", str(ROOT / "src" / "safeinit"), str(source / "src")], check=True)
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps",
                    "--no-build-isolation", "-w", str(wheels), str(source)], check=True,
                   timeout=600)
    wheel = next(wheels.glob("safeinit-*.whl"))
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True,
                   timeout=600)
    python = venv / "bin" / "python"
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()"
                                "['purelib'])"], capture_output=True, text=True,
                               check=True).stdout.strip())
    # the wheel alone, into the fresh environment (pip --python: its scripts run its python)
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q",
                    "--no-deps", "--no-index", str(wheel)], check=True, timeout=600)
    # its dependencies: the lock environment's packages, after the fresh environment's own
    (site / "zz_locked_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(MLFLOW_DISABLE_TELEMETRY="true", PATH=f"{venv / 'bin'}:{env.get('PATH', '')}")

    def run(*args):
        return subprocess.run(list(args), capture_output=True, text=True, env=env, timeout=600,
                              cwd=tmp_path)

    check = run(str(python), "-c", (
        "import sys, safeinit; from importlib import metadata; "
        "from packaging.requirements import Requirement; "
        "req = [Requirement(r) for r in metadata.requires('safeinit') if 'extra' not in r]; "
        "bad = [str(r) for r in req if not r.specifier.contains(metadata.version(r.name), "
        "prereleases=True)]; print(safeinit.__file__); print(len(req)); print(bad)"))
    assert check.returncode == 0, check.stderr[-2000:]
    where, count, bad = check.stdout.split("\n")[:3]
    assert where.startswith(str(venv)), f"safeinit imported from {where}, not the wheel"
    assert int(count) >= 10 and bad == "[]", check.stdout
    command = venv / "bin" / "safeinit"
    assert command.read_text().splitlines()[0].startswith(f"#!{venv}")  # its own python runs it
    helped = run(str(command), "--help")
    assert helped.returncode == 0 and "choose" in helped.stdout, helped.stderr[-2000:]
    choose_help = run(str(command), "choose", "--help")
    assert "usage: safeinit choose" in choose_help.stdout and "--tracking-uri" in choose_help.stdout
    _tiny_selector_files(tmp_path)
    chosen = run(str(command), "choose", "--scene", "scene.json", "--model-file",
                 "logistic.skops", "--report", "logistic.json", "--danger-radius", "4",
                 "--candidates", "3")
    assert chosen.returncode == 0, chosen.stderr[-2000:]
    out = json.loads(chosen.stdout)
    assert len(out["scores"]) == 3 and out["chosen"] == int(np.argmax(out["scores"]))
