"""Online time of every learned selector on one evaluation cell of 200 runs x 10 candidates.

Loads the fitted selectors of one (``setting``, ``n``) from a finished run (``results``:
``<results>/selectors/`` for ``paper_mlp``, ``interaction_gbm``, ``set_net``;
``<results>/models/`` for the feature models ``mlp``, ``logistic``, ``gbm``) and one stored cell
(``<results>/evaluation/<setting>/N<n>/fixed<fixed>.npz``), and times scoring and choosing among
all candidates of the cell (the timed part of ``safeinit.selection.selectors.timed_choice``). Unit:
cells (also candidates). ``selectors`` reads the trained selectors from another folder, so a
selector retrained elsewhere can be timed against the run's cells.

For a selector on the interaction features two more cases split it: computing the features
(numba kernel, ``<name>/features``) and scoring them with the model (``<name>/model``, compiled
ensemble for histogram boosting). The case ``simulation`` simulates the candidates of the cell's
first ``simulation_runs`` runs on one thread (unit: candidates), what a rollout of the cell pays
per candidate.
"""

from __future__ import annotations

import functools

import yaml

from safeinit.models.kinds import load_model
from safeinit.evaluation.selector_tables import read_cell
from safeinit.selection.selectors import FeatureModelSelector
from safeinit.selection.selectors import choose
from safeinit.selection.selectors import load_selector
from safeinit.sim.simulator import SimulationParams
from safeinit.sim.simulator import simulate
from safeinit.core.specs import SimulationSpec
from safeinit.reach.value_grid import load_value_grid

from _common import Case, MissingInput, Workload, cell_scenes, repo_path, require

PARAMETERS = {"results": "results", "selectors": None, "config": "config.yaml",
              "setting": "v6_r4", "n": 6, "fixed": 0, "simulation_runs": 10}
QUICK = {"n": 4, "simulation_runs": 2}
#: selectors of ``<results>/selectors/`` and the feature models of ``<results>/models/``
STORED_SELECTORS = ("paper_mlp", "interaction_gbm", "set_net")
FEATURE_MODELS = {"mlp": ".pt", "logistic": ".skops", "gbm": ".skops"}
INTERACTION_SELECTORS = ("interaction_gbm",)


def cases(params: dict) -> list[Case]:
    base = repo_path(params["results"])
    setting, n = params["setting"], params["n"]

    @functools.lru_cache(maxsize=None)
    def inputs():
        """The run's grid and the cell, read once for every case."""
        grid = load_value_grid(require(base / "value_grids" / f"{setting}.npz", "value grid"))
        cell = read_cell(require(base / "evaluation" / setting / f"N{n}" /
                                 f"fixed{params['fixed']}.npz", "evaluation cell"))
        return grid, cell

    @functools.lru_cache(maxsize=None)
    def selector_of(name):
        grid, _ = inputs()
        if name in FEATURE_MODELS:
            config = yaml.safe_load(repo_path(params["config"]).read_text())
            feature_map = {"map": "ccw", "reference": config["features"]["reference"],
                           "heading_encoding": config["features"]["heading_encoding"]}
            path = base / "models" / setting / f"N{n}" / f"{name}{FEATURE_MODELS[name]}"
            return FeatureModelSelector(name, load_model(require(path, f"trained {name}")),
                                        feature_map)
        folder = repo_path(params["selectors"]) if params["selectors"] else base / "selectors"
        folder = folder / setting / f"N{n}"
        model = next(folder.glob(f"{name}.[ps][tk]*"), None)
        if model is None:
            raise MissingInput(f"no trained {name} in {folder}")
        return load_selector(name, model, report_path=folder / f"{name}.json", grid=grid)

    def cell_units(cell):
        runs, candidates = cell["candidates"].shape[:2]
        return {"cells": 1, "candidates": runs * candidates}

    def online(name):
        def prepare():
            selector, (_, cell) = selector_of(name), inputs()
            cand, goals, mask = cell["candidates"], cell["goals"], cell["fixed_mask"]
            return Workload(lambda: choose(selector.score(cand, goals, mask)), cell_units(cell))
        return prepare

    def interaction_part(name, part):
        def prepare():
            selector, (_, cell) = selector_of(name), inputs()
            states, goals = cell_scenes(cell)
            if part == "features":
                call = functools.partial(selector.features, states, goals)
            else:
                call = functools.partial(selector.predict_p1, selector.features(states, goals))
            return Workload(call, cell_units(cell))
        return prepare

    def rollout():
        grid, cell = inputs()
        config = yaml.safe_load(repo_path(params["config"]).read_text())
        sim = SimulationParams.from_spec(SimulationSpec.from_config(config, setting))
        runs = min(params["simulation_runs"], len(cell["candidates"]))
        states, goals = cell_scenes({"candidates": cell["candidates"][:runs],
                                     "goals": cell["goals"][:runs]})
        return Workload(lambda: simulate(states, goals, grid, sim, threads=1),
                        {"candidates": len(states)},
                        warm_up=lambda: simulate(states[:1], goals[:1], grid, sim, threads=1))

    config = {"results": str(params["results"]), "selectors": params["selectors"],
              "setting": setting, "n_vehicles": n, "fixed": params["fixed"]}
    found = []
    for name in (*STORED_SELECTORS, *FEATURE_MODELS):
        found.append(Case(name, "cells", {**config, "selector": name}, online(name)))
        if name in INTERACTION_SELECTORS:
            found += [Case(f"{name}/{part}", "cells", {**config, "selector": name, "part": part},
                           interaction_part(name, part), share_of=name)
                      for part in ("features", "model")]
    found.append(Case("simulation", "candidates",
                      {**config, "runs": params["simulation_runs"], "threads": 1}, rollout))
    return found
