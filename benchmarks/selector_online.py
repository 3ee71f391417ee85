"""Online time of every learned selector on one evaluation cell of 200 runs x 10 candidates.

Loads the fitted selectors of one (setting, N) from a finished run (``results/selectors/``,
``results/models/``) and one stored cell (``results/evaluation/<setting>/N<n>/fixed<f>.npz``),
then times scoring and choosing among all candidates of the cell
(``safeinit.selection.selectors.timed_choice``: one untimed warm-up, then wall time), ``--repeats`` times,
and prints the median and the fastest time per cell (ms). Also the measured simulation time per
candidate with one thread, and what a rollout of the cell costs at that rate.

For a selector on the interaction features it also prints the split: computing the features
(numba kernel) and scoring them with the model (compiled ensemble for histogram boosting). The
trained selectors are read from ``--selectors`` (default ``<results>/selectors``), so a selector
retrained elsewhere can be timed against the run's cells.

    python benchmarks/selector_online.py [--results results] [--selectors DIR] [--setting v6_r4] [--n 6] [--fixed 0]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from safeinit.models import load_model  # noqa: E402
from safeinit.evaluation.selector_tables import read_cell, simulation_seconds_per_candidate  # noqa: E402
from safeinit.selection.selectors import FeatureModelSelector, load_selector, timed_choice  # noqa: E402
from safeinit.sim.simulator import SimulationParams  # noqa: E402
from safeinit.core.specs import SimulationSpec  # noqa: E402
from safeinit.reach.value_grid import load_value_grid  # noqa: E402


def split_time(selector, cell, repeats) -> str:
    """Median time (ms) of the features and of the model on the cell's candidates."""
    import time

    runs, n_cand, n = cell["candidates"].shape[:3]
    states = cell["candidates"].reshape(-1, n, 3)
    goals = np.broadcast_to(cell["goals"][:, None], (runs, n_cand, n, 2)).reshape(-1, n, 2)
    X = selector.features(states, goals)
    selector.predict_p1(X)
    feature_s, model_s = [], []
    for _ in range(repeats):
        started = time.perf_counter()
        X = selector.features(states, goals)
        middle = time.perf_counter()
        selector.predict_p1(X)
        model_s.append(time.perf_counter() - middle)
        feature_s.append(middle - started)
    kind = getattr(selector.model, "kind", "?")
    return (f"features {1000 * np.median(feature_s):.2f} ms, model ({kind}, "
            f"{X.shape[1]} features) {1000 * np.median(model_s):.2f} ms (medians)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", default="results")
    parser.add_argument("--config", default="config.yaml")
    parser.add_argument("--setting", default="v6_r4")
    parser.add_argument("--n", type=int, default=6)
    parser.add_argument("--fixed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--selectors", default=None, help="folder of the trained selectors")
    args = parser.parse_args()
    config = yaml.safe_load(Path(args.config).read_text())
    base = Path(args.results)
    grid = load_value_grid(base / "value_grids" / f"{args.setting}.npz")
    cell = read_cell(base / "evaluation" / args.setting / f"N{args.n}" / f"fixed{args.fixed}.npz")
    runs, n_cand = cell["success"].shape
    feature_map = {"map": "ccw", "reference": config["features"]["reference"],
                   "heading_encoding": config["features"]["heading_encoding"]}
    selectors = {}
    for name in ("paper_mlp", "interaction_gbm"):
        path = Path(args.selectors or base / "selectors") / args.setting / f"N{args.n}"
        model = next(path.glob(f"{name}.[ps][tk]*"), None)
        if model is not None:
            selectors[name] = load_selector(name, model, report_path=path / f"{name}.json",
                                            grid=grid)
    for name, suffix in (("mlp", ".pt"), ("logistic", ".skops"), ("gbm", ".skops")):
        path = base / "models" / args.setting / f"N{args.n}" / f"{name}{suffix}"
        if path.exists():
            selectors[name] = FeatureModelSelector(name, load_model(path), feature_map)
    print(f"{args.setting} N={args.n} N_fixed={args.fixed}: {runs} runs x {n_cand} candidates, "
          f"{args.repeats} repeats")
    for name, selector in selectors.items():
        times = [timed_choice(selector, cell["candidates"], cell["goals"], cell["fixed_mask"])[2]
                 for _ in range(args.repeats)]
        print(f"  {name:16s} median {1000 * np.median(times):7.2f} ms, fastest "
              f"{1000 * min(times):7.2f} ms per cell")
        if selector.feature_map["map"] == "interaction":
            print("    " + split_time(selector, cell, args.repeats))
    sim = SimulationParams.from_spec(SimulationSpec.from_config(config, args.setting))
    per = simulation_seconds_per_candidate(cell, grid, sim, timing_runs=10)
    print(f"  simulation {1000 * per:.2f} ms per candidate (one thread): rollout of the cell "
          f"{per * runs * n_cand:.2f} s")


if __name__ == "__main__":
    main()
