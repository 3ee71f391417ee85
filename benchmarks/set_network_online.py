"""CPU time of set_net's online phase on one stored cell of 200 runs x 10 candidates.

Times (``time.process_time``, steadier than wall time on a shared machine; one torch thread) the
feature computation (``safeinit.set_network.set_feature_matrix``) and the network's forward pass
separately, median of ``--repeats``. The weights do not change the cost, so the network is fitted
for one epoch on a few scenes of the cell's own setting only to have one.

    python benchmarks/set_network_online.py --results results [--setting v6_r4] [--n 6] [--hidden 32]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from safeinit.selector_tables import read_cell  # noqa: E402
from safeinit.set_network import SetFeatureParams, SetNetworkRanker, set_feature_matrix  # noqa: E402
from safeinit.value_grid import load_value_grid  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", default="results")
    parser.add_argument("--setting", default="v6_r4")
    parser.add_argument("--n", type=int, default=6)
    parser.add_argument("--fixed", type=int, default=0)
    parser.add_argument("--hidden", type=int, default=32)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    base = Path(args.results)
    grid = load_value_grid(base / "value_grids" / f"{args.setting}.npz")
    speed, radius = {"v6_r4": (6.0, 4.0), "v5_r5": (5.0, 5.0)}[args.setting]
    params = SetFeatureParams(speed, radius)
    cell = read_cell(base / "evaluation" / args.setting / f"N{args.n}" / f"fixed{args.fixed}.npz")
    runs, n_cand, n = cell["candidates"].shape[:3]
    states = cell["candidates"].reshape(-1, n, 3)
    goals = np.ascontiguousarray(np.broadcast_to(cell["goals"][:, None], (runs, n_cand, n, 2))
                                 .reshape(-1, n, 2))
    X = set_feature_matrix(states, goals, grid, params)
    model = SetNetworkRanker(hidden_units=args.hidden, epochs=1, loss="pointwise", bce_weight=1.0)
    model.fit(X[:200], cell["success"].reshape(-1)[:200].astype(int),
              np.repeat(np.arange(20), n_cand))
    model.decision_function(X[:10])
    feature_s, forward_s = [], []
    for _ in range(args.repeats):
        t = time.process_time()
        X = set_feature_matrix(states, goals, grid, params)
        feature_s.append(time.process_time() - t)
        t = time.process_time()
        model.decision_function(X)
        forward_s.append(time.process_time() - t)
    print(f"{args.setting} N={n}: {runs} runs x {n_cand} candidates, hidden {args.hidden}: "
          f"features {1000 * np.median(feature_s):.1f} ms CPU, forward "
          f"{1000 * np.median(forward_s):.1f} ms CPU per cell (median of {args.repeats})")


if __name__ == "__main__":
    main()
