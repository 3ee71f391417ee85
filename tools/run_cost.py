"""CPU time per simulated run against N, for sizing runs (e.g. config/large_n.yaml, the L sweep).

Training-like runs (docs/method.md sections 4 and 6: nominal circle ``10 + 2 (N - 3)``, one box
draw, permuted antipodal goals; the candidates of the evaluation follow the same distribution)
simulated on one thread with the default controller; ``time.process_time`` is steadier than wall
time on a busy machine. Grids: ``<grid-dir>/<setting>.npz`` (the pipeline's value grids).

    python tools/run_cost.py [--sizes 4 5 6 7 8 9 10] [--runs 1000]
                                  [--grid-dir results/value_grids]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from safeinit.sim.scenarios import ScenarioParams, training_runs  # noqa: E402
from safeinit.sim.simulator import SimulationParams, simulate  # noqa: E402
from safeinit.reach.value_grid import load_value_grid  # noqa: E402

# after safeinit, which pins the CPU kernels of numpy and torch before they load
import numpy as np  # noqa: E402

SETTINGS = {"v6_r4": (6.0, 4.0), "v5_r5": (5.0, 5.0)}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=list(range(4, 11)))
    parser.add_argument("--runs", type=int, default=1000)
    parser.add_argument("--grid-dir", type=Path,
                        default=Path(__file__).resolve().parents[1] / "results/value_grids")
    args = parser.parse_args(argv)
    print(f"{'setting':>7} {'N':>3} {'cpu ms/run':>10} {'wall ms/run':>11} {'success':>8} "
          f"{'mean steps':>10}")
    for setting, (speed, radius) in SETTINGS.items():
        grid = load_value_grid(args.grid_dir / f"{setting}.npz")
        params = SimulationParams(speed, radius)
        for n in args.sizes:
            states, goals = training_runs(np.random.default_rng([1, n]), n, args.runs,
                                          ScenarioParams())
            simulate(states[:2], goals[:2], grid, params, threads=1)  # compile / load cache
            cpu, wall = time.process_time(), time.perf_counter()
            result = simulate(states, goals, grid, params, threads=1)
            cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
            print(f"{setting:>7} {n:>3} {1e3 * cpu / args.runs:>10.3f} "
                  f"{1e3 * wall / args.runs:>11.3f} {result.success.mean():>8.3f} "
                  f"{result.steps.mean():>10.0f}", flush=True)


if __name__ == "__main__":
    main()
