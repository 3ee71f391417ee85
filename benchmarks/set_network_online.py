"""Online time of set_net on every stored evaluation cell (200 runs x 10 candidates), per N.

Loads the trained ``set_net`` of each (setting, N) of a finished run
(``<results>/selectors/<setting>/N<n>/set_net.pt``) and every stored cell
(``<results>/evaluation/<setting>/N<n>/fixed<f>.npz``), and times what the evaluation and the
online API run: scoring every candidate of the cell and choosing
(``safeinit.selection.selectors.timed_choice``, whose scorer for ``set_net`` is the fused numba pass of
``safeinit.models.set_scoring``: features and network, no feature matrix). Wall time, median of
``--repeats`` after one warm-up, on ``--threads`` threads (the bits do not depend on it). Prints
every cell, then the mean and the largest median per N and over all cells.

With ``--split`` it also times, on each N's ``N_fixed = 0`` cell, the features alone
(``set_network.set_features``) and torch's forward pass on them
(``SetNetworkRanker.torch_decision_function``, the training graph on the pinned portable
kernels, one thread): what the online phase cost before the numba scorer.

With ``--untrained H:E:L ...`` it times networks of other architectures instead (``H`` hidden
units, ``E`` edge units, ``L`` edge layers; initial weights, standardised on the cell: the cost
does not depend on the weights) on each N's ``N_fixed = 0`` cell.

A cell's line gives the median and the fastest call; on a shared machine the fastest is what the
code costs, the median what it got.

    python benchmarks/set_network_online.py --results results [--settings v6_r4 v5_r5] [--ns 4 5 6] [--threads 1 2] [--split]
    python benchmarks/set_network_online.py --results results --untrained 32:32:2 24:16:2 16:16:2
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from safeinit.evaluation.selector_tables import read_cell  # noqa: E402
from safeinit.selection.selectors import choose, load_selector  # noqa: E402
from safeinit.models.set_network import set_feature_matrix, set_features  # noqa: E402
from safeinit.reach.value_grid import load_value_grid  # noqa: E402


def timings_ms(fn, repeats: int) -> tuple[float, float]:
    """``(median, fastest)`` wall time (ms) of ``repeats`` calls after one warm-up (numba
    compilation or cache load, torch's first call)."""
    fn()
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        fn()
        times.append(time.perf_counter() - started)
    return 1000.0 * float(np.median(times)), 1000.0 * float(np.min(times))


def median_ms(fn, repeats: int) -> float:
    return timings_ms(fn, repeats)[0]


def cell_scenes(cell):
    runs, n_cand, n = cell["candidates"].shape[:3]
    states = cell["candidates"].reshape(-1, n, 3)
    goals = np.broadcast_to(cell["goals"][:, None], (runs, n_cand, n, 2)).reshape(-1, n, 2)
    return states, np.ascontiguousarray(goals)


def time_architectures(base: Path, args) -> None:
    """The online time of initial networks of ``args.untrained`` on each N's first cell."""
    import torch

    from safeinit.models.set_network import SetFeatureParams, SetNetworkRanker

    for spec in args.untrained:
        hidden, edge_units, edge_layers = (int(x) for x in spec.split(":"))
        for setting in args.settings:
            grid = load_value_grid(base / "value_grids" / f"{setting}.npz")
            params = SetFeatureParams(float(grid.metadata["speed"]),
                                      float(grid.metadata["danger_radius"]))
            for n in args.ns:
                cell = read_cell(base / "evaluation" / setting / f"N{n}" / "fixed0.npz")
                states, goals = cell_scenes(cell)
                model = SetNetworkRanker(hidden_units=hidden, edge_units=edge_units,
                                         edge_layers=edge_layers)
                vehicle, pair, _ = model._tensors(set_feature_matrix(states[:500], goals[:500],
                                                                     grid, params))
                model.network_ = model._initial_network(vehicle, pair,
                                                        torch.Generator().manual_seed(0)).eval()
                model.n_vehicles_ = n
                ms = median_ms(lambda: model.scene_decision_function(states, goals, grid, params),
                               args.repeats)
                print(f"{setting} N={n} hidden {hidden}, edge units {edge_units}, {edge_layers} "
                      f"edge layers (untrained): {ms:.2f} ms per cell", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", default="results")
    parser.add_argument("--settings", nargs="+", default=["v6_r4", "v5_r5"])
    parser.add_argument("--ns", nargs="+", type=int, default=[4, 5, 6])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--threads", nargs="+", type=int, default=[1])
    parser.add_argument("--split", action="store_true",
                        help="also time the features alone and torch's forward pass (N_fixed 0)")
    parser.add_argument("--untrained", nargs="+", default=None, metavar="H:E:L",
                        help="time initial networks of these architectures instead")
    args = parser.parse_args()
    base = Path(args.results)
    if args.untrained:
        return time_architectures(base, args)
    rows = []
    for setting in args.settings:
        grid = load_value_grid(base / "value_grids" / f"{setting}.npz")
        for n in args.ns:
            folder = base / "selectors" / setting / f"N{n}"
            selector = load_selector("set_net", folder / "set_net.pt",
                                     report_path=folder / "set_net.json", grid=grid)
            model = selector.model
            arch = (f"hidden {model.hidden_units}, edge units {model.edge_units}, "
                    f"{model.edge_layers} edge layers")
            for fixed in range(n):
                cell = read_cell(base / "evaluation" / setting / f"N{n}" / f"fixed{fixed}.npz")
                cand, goals, mask = cell["candidates"], cell["goals"], cell["fixed_mask"]
                for threads in args.threads:
                    selector.threads = threads

                    def online():
                        return choose(selector.score(cand, goals, mask))

                    ms, fastest = timings_ms(online, args.repeats)
                    rows.append((setting, n, fixed, threads, ms, fastest))
                    print(f"{setting} N={n} fixed={fixed} threads={threads}: {ms:.2f} ms per cell "
                          f"(fastest {fastest:.2f}; {cand.shape[0]} runs x {cand.shape[1]} "
                          f"candidates; {arch})", flush=True)
                if args.split and fixed == 0:
                    states, scene_goals = cell_scenes(cell)
                    params = selector._set
                    X = set_feature_matrix(states, scene_goals, grid, params)
                    f_ms = median_ms(lambda: set_features(states, scene_goals, grid, params),
                                     args.repeats)
                    t_ms = median_ms(lambda: model.torch_decision_function(X), args.repeats)
                    print(f"  split: features alone {f_ms:.2f} ms; torch forward on them "
                          f"{t_ms:.2f} ms", flush=True)
    table = np.array([r[1:] for r in rows], dtype=float)
    for threads in args.threads:
        sel = table[:, 2] == threads
        for label, keep in [(f"N={n}", sel & (table[:, 0] == n)) for n in args.ns] + \
                [("all cells", sel)]:
            med, fast = table[keep, 3], table[keep, 4]
            print(f"threads={threads} {label}: median per cell: mean {med.mean():.2f} ms, "
                  f"largest {med.max():.2f} ms; fastest per cell: mean {fast.mean():.2f} ms, "
                  f"largest {fast.max():.2f} ms ({med.size} cells)")


if __name__ == "__main__":
    main()
