"""Online time of set_net per stored evaluation cell (200 runs x 10 candidates), per N.

Loads the trained ``set_net`` of each (setting, N) of a finished run (``results``:
``<results>/selectors/<setting>/N<n>/set_net.pt``) and its stored cells
(``<results>/evaluation/<setting>/N<n>/fixed<f>.npz``; ``fixed``: which N_fixed, default all),
and times what the evaluation and the online API run: scoring every candidate of the cell and
choosing (``safeinit.selection.selectors.timed_choice``'s timed part, whose scorer for ``set_net`` is the
fused numba pass of ``safeinit.models.set_scoring``: features and network, no feature matrix), on each
of ``threads`` numba threads (the bits do not depend on it). Unit: cells (also candidates).

With ``split`` two more cases per (setting, N) on the ``N_fixed = 0`` cell: the features alone
(``set_features.set_features``) and torch's forward pass on them
(``SetNetworkRanker.torch_decision_function``, the training graph on the pinned portable
kernels): the cost of the same online phase without the numba scorer.

With ``untrained`` (``["H:E:L", ...]``: ``H`` hidden units, ``E`` edge units, ``L`` edge layers)
it times initial networks of those architectures on each N's ``N_fixed = 0`` cell instead
(standardised on the cell's first 500 scenes; the cost does not depend on the weights).
"""

from __future__ import annotations

import functools

from safeinit.evaluation.selector_tables import read_cell
from safeinit.selection.selectors import choose
from safeinit.selection.selectors import load_selector
from safeinit.features.set_features import SetFeatureParams, set_feature_matrix, set_features
from safeinit.models.set_network import SetNetworkRanker

from _common import Case, Workload, grids_of_run, cell_scenes, repo_path, require

PARAMETERS = {"results": "results", "settings": ["v6_r4", "v5_r5"], "ns": [4, 5, 6],
              "fixed": None, "threads": [1], "split": False, "untrained": []}
QUICK = {"settings": ["v6_r4"], "ns": [4], "fixed": [0]}


def cases(params: dict) -> list[Case]:
    base = repo_path(params["results"])
    grid_of = grids_of_run(base)

    @functools.lru_cache(maxsize=None)
    def selector_of(setting, n):
        folder = base / "selectors" / setting / f"N{n}"
        return load_selector("set_net", require(folder / "set_net.pt", "trained set_net"),
                             report_path=folder / "set_net.json", grid=grid_of(setting))

    def cell_of(setting, n, fixed):
        path = base / "evaluation" / setting / f"N{n}" / f"fixed{fixed}.npz"
        return read_cell(require(path, "evaluation cell"))

    def cell_units(cell):
        runs, candidates = cell["candidates"].shape[:2]
        return {"cells": 1, "candidates": runs * candidates}

    def online(setting, n, fixed, threads):
        def prepare():
            selector, cell = selector_of(setting, n), cell_of(setting, n, fixed)
            cand, goals, mask = cell["candidates"], cell["goals"], cell["fixed_mask"]

            def choose_in_cell():
                selector.threads = threads  # the selector is shared by the thread cases
                return choose(selector.score(cand, goals, mask))
            return Workload(choose_in_cell, cell_units(cell))
        return prepare

    def split_part(setting, n, part):
        def prepare():
            selector, cell = selector_of(setting, n), cell_of(setting, n, 0)
            states, goals = cell_scenes(cell)
            grid, features = grid_of(setting), selector._set
            if part == "features_only":
                call = functools.partial(set_features, states, goals, grid, features)
            else:
                X = set_feature_matrix(states, goals, grid, features)
                call = functools.partial(selector.model.torch_decision_function, X)
            return Workload(call, cell_units(cell))
        return prepare

    def untrained(setting, n, spec):
        def prepare():
            import torch

            hidden, edge_units, edge_layers = (int(x) for x in spec.split(":"))
            grid, cell = grid_of(setting), cell_of(setting, n, 0)
            features = SetFeatureParams(float(grid.metadata["speed"]),
                                        float(grid.metadata["danger_radius"]))
            states, goals = cell_scenes(cell)
            model = SetNetworkRanker(hidden_units=hidden, edge_units=edge_units,
                                     edge_layers=edge_layers)
            vehicle, pair, _ = model._tensors(set_feature_matrix(states[:500], goals[:500], grid,
                                                                 features))
            model.network_ = model._initial_network([(vehicle, pair)],
                                                    torch.Generator().manual_seed(0)).eval()
            model.n_vehicles_ = n
            return Workload(functools.partial(model.scene_decision_function, states, goals, grid,
                                              features), cell_units(cell))
        return prepare

    for spec in params["untrained"]:
        if len(str(spec).split(":")) != 3:
            raise ValueError(f"set_network_online: untrained {spec!r}: expected H:E:L")
    found = []
    for setting in params["settings"]:
        for n in params["ns"]:
            config = {"results": str(params["results"]), "setting": setting, "n_vehicles": n}
            if params["untrained"]:
                for spec in params["untrained"]:
                    found.append(Case(f"{setting}/N{n}/untrained_{spec.replace(':', 'x')}", "cells",
                                      {**config, "fixed": 0, "architecture": spec},
                                      untrained(setting, n, spec)))
                continue
            for fixed in params["fixed"] if params["fixed"] is not None else range(n):
                for threads in params["threads"]:
                    found.append(Case(f"{setting}/N{n}/fixed{fixed}/threads{threads}", "cells",
                                      {**config, "fixed": fixed, "threads": threads},
                                      online(setting, n, fixed, threads)))
            if params["split"]:
                for part in ("features_only", "torch_forward"):
                    found.append(Case(f"{setting}/N{n}/fixed0/{part}", "cells",
                                      {**config, "fixed": 0, "part": part},
                                      split_part(setting, n, part)))
    return found
