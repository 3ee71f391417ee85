"""Wall time of one online call as a user makes it: ``safeinit choose`` in a fresh process.

Each call starts ``python -m safeinit.cli.choose`` for one scene of ``n`` vehicles (a draw of the
training distribution) and waits for its JSON: the interpreter's start, the imports, loading the
selector (from its files, or from the registry of the finished run ``results``), scoring and
choosing among ``candidates`` candidates. The runner's warm-up call fills the caches a second
call finds on any machine (numba's compiled kernels, the files in the page cache); every timed
call is a new process. Cases ``files/<selector>`` (``--model-file``) and ``registry/<selector>``
(``--model``); unit: calls. Targets (issue 23): files <= 2 s, registry <= 5 s.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from safeinit.sim.scenarios import ScenarioParams, draw_scenarios

from _common import REPO, Case, Workload, repo_path, require

# after safeinit, which pins the CPU kernels of numpy and torch before they load
import numpy as np

PARAMETERS = {"results": "results", "setting": "v6_r4", "n": 4, "candidates": 10,
              "selectors": ["interaction_gbm", "paper_mlp", "set_net"]}
QUICK = {"selectors": ["interaction_gbm"]}
IN_DEFAULT_SET = False  # a minute of fresh processes; run it by name


def _scene_file(n: int) -> Path:
    scen = draw_scenarios(np.random.default_rng(np.random.SeedSequence(0)), n, 1,
                          ScenarioParams())
    handle, path = tempfile.mkstemp(prefix="online_start_", suffix=".json")
    with os.fdopen(handle, "w") as out:
        json.dump({"starts": scen.original_states[0].tolist(), "goals": scen.goals[0].tolist()},
                  out)
    return Path(path)


def _choose(arguments: list[str]):
    env = dict(os.environ, PYTHONPATH=str(REPO / "src"), MLFLOW_DISABLE_TELEMETRY="true")
    done = subprocess.run([sys.executable, "-m", "safeinit.cli.choose", *arguments],
                          capture_output=True, text=True, env=env, timeout=600)
    if done.returncode != 0:
        raise RuntimeError(f"safeinit choose failed: {done.stderr.strip()[-500:]}")
    return json.loads(done.stdout)


def cases(params: dict) -> list[Case]:
    base = repo_path(params["results"])
    setting, n = params["setting"], int(params["n"])
    folder = base / "selectors" / setting / f"N{n}"
    store = base / "mlflow" / "mlflow.db"

    def prepare(source: str, name: str):
        def build():
            if source == "files":
                model = next(folder.glob(f"{name}.[ps][tk]*"), None)
                require(folder / f"{name}.json", f"trained {name}")
                how = ["--model-file", str(require(model or folder / f"{name}.pt",
                                                   f"trained {name}")),
                       "--report", str(folder / f"{name}.json")]
            else:
                how = ["--model", f"safeinit-{setting}-N{n}-{name}", "--tracking-uri",
                       f"sqlite:///{require(store, 'MLflow store')}"]
            scene = _scene_file(n)
            arguments = ["--scene", str(scene), *how, "--candidates", str(params["candidates"])]

            def figures(out):
                return {"load_ms": out["load_ms"], "online_ms": out["online_ms"]}

            return Workload(lambda: _choose(arguments), {"calls": 1}, figures=figures)
        return build

    config = {"results": str(params["results"]), "setting": setting, "n_vehicles": n,
              "candidates": int(params["candidates"])}
    return [Case(f"{source}/{name}", "calls", {**config, "source": source, "selector": name},
                 prepare(source, name), max_repeat=5)
            for source in ("files", "registry") for name in params["selectors"]]
