"""The simulator of two source trees, timed in alternation, with their outputs compared bit for bit.

A change that should make the simulator faster and change no bit is judged here: each tree runs
in its own worker process (``PYTHONPATH=<tree>/src``), both build the same batches (the circle
scenario of ``bench_simulate.py``, one value grid file), and the driver sends
them the same case in turn, round after round, alternating which goes first. The CPU time of
every call is kept; the figure is the median of the per-round ratios new / base, which cancels
the drift of a shared machine (on the 2-core AMD EPYC VM the same call varies by 20-60% from one
minute to the next, but both trees drift alike within a round). The workers also return a SHA-256
of every output array of every case, which must be equal.

    python benchmarks/compare_simulate.py --base /path/to/old/checkout --new . --rounds 12

A worker uses only ``simulate``, ``SimulationParams``, ``draw_scenarios`` and
``disturbance_from_config``, so an older tree can be the base. Prints one line per case and the
digests; exits with 1 if the outputs differ.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve()
LEVELS = ("none", "medium", "high")
SIZES = (4, 6)


def worker(grid_path: str, runs: int) -> None:
    """Build every case, answer ``<case>`` lines on stdin with one call's CPU seconds."""
    import time

    import safeinit  # noqa: F401  (pins the CPU kernels before numpy loads)
    from safeinit.core.mismatch import disturbance_from_config
    from safeinit.reach.value_grid import load_value_grid
    from safeinit.sim.scenarios import ScenarioParams, draw_scenarios
    from safeinit.sim.simulator import SimulationParams, simulate

    import numpy as np

    grid = load_value_grid(grid_path)
    cases, digest = {}, hashlib.sha256()
    for level in LEVELS:
        for n in SIZES:
            scenes = draw_scenarios(np.random.default_rng([2021, n]), n, runs, ScenarioParams())
            params = SimulationParams(6.0, 4.0, disturbance=disturbance_from_config(
                {"level": level}, 1.0))
            seeds = (np.arange(runs, dtype=np.uint64) * np.uint64(7919) + np.uint64(11)
                     if params.disturbance is not None else None)
            call = (scenes.original_states, scenes.goals, grid, params)
            result = simulate(*call, threads=1, run_seeds=seeds)  # compiles; the digest
            for name in ("success", "violations", "arrived", "arrival_time", "min_distance",
                         "steps", "vehicle_steps"):
                digest.update(np.ascontiguousarray(getattr(result, name)).tobytes())
            cases[f"{level}/N{n}"] = (call, seeds)
    print("ready", digest.hexdigest(), flush=True)
    for line in sys.stdin:
        call, seeds = cases[line.strip()]
        start = time.process_time()
        simulate(*call, threads=1, run_seeds=seeds)
        print(time.process_time() - start, flush=True)


def start_worker(tree: Path, grid: Path, runs: int) -> tuple[subprocess.Popen, str]:
    env = dict(os.environ, PYTHONPATH=str(tree / "src"))
    proc = subprocess.Popen([sys.executable, str(HERE), "--worker", str(grid), str(runs)],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)
    word, digest = proc.stdout.readline().split()
    assert word == "ready", word
    return proc, digest


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--base", type=Path, required=True, help="the reference checkout")
    parser.add_argument("--new", type=Path, default=HERE.parents[1], help="the changed checkout")
    parser.add_argument("--rounds", type=int, default=12)
    parser.add_argument("--runs", type=int, default=1000, help="runs per batch")
    parser.add_argument("--grid", type=Path, help="a v6_r4 value grid file (default: the "
                        "101^3 grid of bench_simulate's cache, solved once)")
    args = parser.parse_args(argv)
    if args.grid is None:
        sys.path[:0] = [str(HERE.parents[1] / "src"), str(HERE.parent)]
        from _common import cached_grid
        grid = cached_grid("v6_r4", 101, "/tmp/safeinit_bench")  # noqa: F841 (writes the file)
        args.grid = Path("/tmp/safeinit_bench/grid_v6_r4_101.npz")
    trees = {"base": args.base.resolve(), "new": args.new.resolve()}
    workers = {name: start_worker(tree, args.grid, args.runs) for name, tree in trees.items()}
    keys = [f"{level}/N{n}" for level in LEVELS for n in SIZES]
    times = {name: {key: [] for key in keys} for name in trees}
    for round_ in range(args.rounds):
        for key in keys:
            for name in (("base", "new") if round_ % 2 == 0 else ("new", "base")):
                proc = workers[name][0]
                proc.stdin.write(key + "\n")
                proc.stdin.flush()
                times[name][key].append(float(proc.stdout.readline()))
    print(f"{'case':10s} {'base ms':>9s} {'new ms':>9s} {'new/base':>9s}  (CPU time, median of "
          f"{args.rounds} rounds; ratio: median of the per-round ratios)")
    for key in keys:
        base, new = times["base"][key], times["new"][key]
        ratio = statistics.median(b / a for a, b in zip(base, new))
        print(f"{key:10s} {statistics.median(base) * 1e3:9.1f} {statistics.median(new) * 1e3:9.1f}"
              f" {ratio:9.3f}")
    for name, (proc, digest) in workers.items():
        proc.stdin.close()
        proc.wait()
        print(f"outputs {name}: sha256 {digest[:16]}")
    same = workers["base"][1] == workers["new"][1]
    print("outputs identical" if same else "OUTPUTS DIFFER")
    return 0 if same else 1


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--worker":
        worker(sys.argv[2], int(sys.argv[3]))
    else:
        sys.exit(main())
