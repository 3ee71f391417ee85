"""The package installs: its declared dependencies admit the lock file's pins and cover every
third-party import; in one fresh virtual environment (module fixture ``fresh_env``), first a
registered model loads with only what it declares (its pinned ``requirements.txt`` and the
safeinit source shipped as its code path), then the wheel installs with its declared dependencies
and runs the console command ``safeinit`` (``--help`` and a ``choose`` from files).

Both installs are ``pip install`` from the package index, versions held to the lock file
(``-c environment.txt``), as a user installs safeinit reproducibly: about 2 minutes in all on the
2-core AMD EPYC machine (without the constraints pip's resolution takes far longer).
"""

import ast
import json
import os
import re
import subprocess
import sys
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


LOAD_AND_PREDICT = """
import json, sys
import mlflow, pandas as pd
try:
    import safeinit  # noqa: F401
    sys.exit("safeinit is installed in the clean environment: it proves nothing")
except ImportError:
    pass
model = mlflow.pyfunc.load_model(sys.argv[1])  # puts the model's code path on sys.path
example = json.load(open(sys.argv[2]))
frame = pd.DataFrame(example["data"], columns=example["columns"])
print(json.dumps([float(p) for p in model.predict(frame)]))
"""


@pytest.fixture(scope="module")
def fresh_env(tmp_path_factory):
    """An empty virtual environment (no pip: the running pip installs into it with ``--python``)
    and the environment variables of a process in it (no PYTHONPATH, its own bin first)."""
    venv = tmp_path_factory.mktemp("fresh") / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True,
                   timeout=600)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(MLFLOW_DISABLE_TELEMETRY="true", PATH=f"{venv / 'bin'}:/usr/bin:/bin")
    return venv / "bin" / "python", env


def pip_install(python, *what):
    """``pip install`` into the environment of ``python``, versions held to the lock file.
    ``--no-compile``: Python compiles what the test imports when it imports it; the byte code of
    every other module of torch and mlflow would only cost time."""
    done = subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q",
                           "--no-compile", "-c", str(ROOT / "environment.txt"), *map(str, what)],
                          capture_output=True, text=True, timeout=3600)
    assert done.returncode == 0, done.stderr[-3000:]


@pytest.mark.slow
def test_a_registered_model_loads_with_only_its_declared_requirements(fresh_env, tmp_path):
    """A torch MLP logged as safeinit logs it: its ``requirements.txt`` (pinned, safeinit not
    among them) installed into the empty environment, ``mlflow.pyfunc.load_model`` predicts its
    input example as the model file does."""
    import mlflow

    from safeinit import models, tracking
    from safeinit.features.paper_map import feature_names

    python, env = fresh_env
    uri = f"sqlite:///{tmp_path}/mlflow.db"
    tracking.init_store(uri, "clean-env")
    names = feature_names(3, "raw")
    rng = np.random.default_rng(0)
    X = rng.normal(size=(200, len(names)))
    y = (X[:, 0] > 0).astype(int)
    model = models.TorchMLPClassifier(hidden_units=4, epochs=2, validation_fraction=0.2)
    model.fit(X, y)
    path = models.save_model(model, tmp_path / "mlp.pt")
    run = tracking.TrainingRunRecord("train clean-env", "key-clean-env", {"model": "mlp"},
                                     [], {"val": {"auc": 1.0}}, {"size": 200}, path, names,
                                     input_example=X[:3])
    logged = tracking.log_training_run(uri, "clean-env", run, "safeinit-clean-env-mlp")
    local = Path(mlflow.artifacts.download_artifacts(artifact_uri=logged["model_uri"],
                                                     dst_path=str(tmp_path / "model")))
    requirements = local / "requirements.txt"
    declared_there = requirements.read_text().split()
    assert {r.split("==")[0] for r in declared_there} >= {"mlflow", "torch", "numba", "skops"}
    assert not any(r.startswith("safeinit") for r in declared_there)  # it comes as the code path
    pip_install(python, "-r", requirements)
    done = subprocess.run([str(python), "-c", LOAD_AND_PREDICT, str(local),
                           str(local / "input_example.json")], capture_output=True, text=True,
                          env=env, cwd=tmp_path, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    predicted = json.loads(done.stdout.strip().splitlines()[-1])
    np.testing.assert_allclose(predicted, model.predict_proba(X[:3])[:, 1], rtol=0, atol=1e-6)


@pytest.mark.slow
def test_the_wheel_installs_with_its_declared_dependencies_and_runs_the_command(fresh_env,
                                                                              tmp_path):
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
    python, env = fresh_env
    pip_install(python, wheel)  # and what it declares, from the index

    def run(*args):
        return subprocess.run(list(args), capture_output=True, text=True, env=env, timeout=600,
                              cwd=tmp_path)

    check = run(str(python), "-c", (
        "import sys, safeinit; from importlib import metadata; "
        "from packaging.requirements import Requirement; "
        "req = [Requirement(r) for r in metadata.requires('safeinit') if 'extra' not in r]; "
        "bad = [str(r) for r in req if not r.specifier.contains(metadata.version(r.name), "
        "prereleases=True)]; print(safeinit.__file__); print(len(req)); print(bad); "
        "print(sorted(p for p in sys.path if 'site-packages' in p))"))
    assert check.returncode == 0, check.stderr[-2000:]
    where, count, bad, paths = check.stdout.split("\n")[:4]
    venv = python.parent.parent
    assert where.startswith(str(venv)), f"safeinit imported from {where}, not the wheel"
    assert int(count) >= 10 and bad == "[]", check.stdout
    assert all(p.startswith(str(venv)) for p in ast.literal_eval(paths)), paths  # nothing else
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
