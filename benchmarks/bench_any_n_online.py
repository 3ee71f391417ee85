"""Online time of set_net_any per cell (200 runs x 10 candidates) at every N, one model per setting.

Loads ``set_net_any`` of each setting of a finished run (``results``:
``<results>/selectors/<setting>/set_net_any.pt``; default the ``config/large_n.yaml`` run) and
times scoring every candidate of a cell and choosing, as the evaluation and the online API do
(the fused numba scorer of ``safeinit.models.set_scoring``), on the cells of each N of ``ns``: the
stored evaluation cell (``evaluation/<setting>/N<n>/fixed<f>.npz``) or, for an N it was never
trained or evaluated on, the zero-shot cell (``any_n/<setting>/N<n>/fixed<f>.npz``). Unit: cells.
The issue's targets: <= 10 ms at N = 6 and <= 30 ms at N = 12, one thread.
"""

from __future__ import annotations

import functools

from safeinit.evaluation.any_n import load_any_n_selector
from safeinit.evaluation.selector_tables import read_cell
from safeinit.selection.selectors import choose

from _common import Case, Workload, grids_of_run, repo_path, require

PARAMETERS = {"results": "results/large_n", "settings": ["v6_r4", "v5_r5"], "ns": [4, 6, 8, 10, 12],
              "fixed": [0], "threads": [1]}
QUICK = {"settings": ["v6_r4"], "ns": [6, 12]}


def cases(params: dict) -> list[Case]:
    base = repo_path(params["results"])
    grid_of = grids_of_run(base)

    @functools.lru_cache(maxsize=None)
    def selector_of(setting):
        folder = base / "selectors" / setting
        return load_any_n_selector(require(folder / "set_net_any.pt", "trained set_net_any"),
                                   folder / "set_net_any.json", grid_of(setting), setting)

    def cell_of(setting, n, fixed):
        stored = base / "evaluation" / setting / f"N{n}" / f"fixed{fixed}.npz"
        zero_shot = base / "any_n" / setting / f"N{n}" / f"fixed{fixed}.npz"
        return read_cell(require(stored if stored.exists() else zero_shot, "cell"))

    def online(setting, n, fixed, threads):
        def prepare():
            selector, cell = selector_of(setting), cell_of(setting, n, fixed)
            cand, goals, mask = cell["candidates"], cell["goals"], cell["fixed_mask"]
            runs, candidates = cand.shape[:2]

            def choose_in_cell():
                selector.threads = threads
                return choose(selector.score(cand, goals, mask))
            return Workload(choose_in_cell, {"cells": 1, "candidates": runs * candidates})
        return prepare

    found = []
    for setting in params["settings"]:
        for n in params["ns"]:
            for fixed in params["fixed"]:
                for threads in params["threads"]:
                    config = {"results": str(params["results"]), "setting": setting,
                              "n_vehicles": n, "fixed": fixed, "threads": threads}
                    found.append(Case(f"{setting}/N{n}/fixed{fixed}/threads{threads}", "cells",
                                      config, online(setting, n, fixed, threads)))
    return found
