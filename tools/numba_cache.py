"""Start-up of a process that simulates, with the numba cache cold (compiles) and warm (loads).

Each figure is one fresh ``python`` process that imports ``safeinit.sim.simulator`` and simulates one
tiny batch (4 runs of 3 vehicles, assignment controller, a synthetic 21^3 value grid): its wall
time (interpreter start included) and CPU time, the time of the import and of the first
``simulate`` call, and the cache hits and misses of the package's compiled functions (numba's
dispatcher ``stats``).
The cache lives in a fresh temporary base folder (``SAFEINIT_NUMBA_CACHE_BASE``, see
``safeinit.core.codedeps``; ``NUMBA_CACHE_DIR`` too, for a tree from before it, given with ``--src``):
the first process finds it empty (cold), the next ones find the kernels it compiled (warm). The
processes run a scratch copy of the package; with ``--edit MODULE`` a last process runs after a comment was appended to that copy's ``MODULE`` (e.g. ``assignment``,
which only compiled callers use): it must compile again (misses, a new cache folder), as a
callee's edit must never be served from the old cache.

    python tools/numba_cache.py [--warm 2] [--edit assignment] [--src OTHER_CHECKOUT/src]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import numpy as np
from safeinit.sim.simulator import SimulationParams, simulate
from safeinit.reach.value_grid import ValueGrid
t1 = time.perf_counter()
axis = np.linspace(-25.0, 25.0, 21)
psi = np.linspace(-np.pi, np.pi, 21, endpoint=False)
X, Y, _ = np.meshgrid(axis, axis, psi, indexing="ij")
values = np.hypot(X, Y) - 4.0
gradient = np.stack(np.gradient(values, axis, axis, psi[1] - psi[0]), axis=-1)
grid = ValueGrid(axis, axis, psi, values, gradient, {"speed": 6.0, "danger_radius": 4.0})
angles = np.array([0.0, 2.0 * np.pi / 3, 4.0 * np.pi / 3])
starts = np.stack([10 * np.cos(angles), 10 * np.sin(angles), angles + np.pi], axis=-1)
states = np.repeat(starts[None], 4, axis=0)
goals = -states[..., :2]
simulate(states, goals, grid, SimulationParams(6.0, 4.0))
t2 = time.perf_counter()
from safeinit.pipeline.compile_kernels import dispatcher_cache_counts
hits, misses = dispatcher_cache_counts()
import os
print(json.dumps({"import_s": t1 - t0, "first_call_s": t2 - t1, "hits": hits, "misses": misses,
                  "folder": os.environ["NUMBA_CACHE_DIR"]}))
"""


def run_child(src: Path, base: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(src), SAFEINIT_NUMBA_CACHE_BASE=str(base),
               NUMBA_CACHE_DIR=str(base))
    start, before = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True,
                         check=True).stdout
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
    return {"wall_s": time.perf_counter() - start, "cpu_s": cpu, **json.loads(out.splitlines()[-1])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--warm", type=int, default=2, help="warm processes after the cold one")
    parser.add_argument("--edit", default="assignment",
                        help="package module edited for the last process ('' for none)")
    parser.add_argument("--src", type=Path, default=SRC,
                        help="the src folder of the tree to time (one with "
                             "safeinit.pipeline.compile_kernels, which counts the cache hits)")
    args = parser.parse_args()
    src = args.src.resolve()
    with tempfile.TemporaryDirectory(prefix="safeinit-numba-cache-") as tmp:
        # a copy of the package, edited in place at the end: same path, other content
        base, copy = Path(tmp) / "cache", Path(tmp) / "src"
        shutil.copytree(src / "safeinit", copy / "safeinit",
                        ignore=shutil.ignore_patterns("__pycache__"))
        rows = [("cold", run_child(copy, base))]
        rows += [(f"warm {k + 1}", run_child(copy, base)) for k in range(args.warm)]
        if args.edit:
            module = copy / "safeinit" / f"{args.edit}.py"
            module.write_text(module.read_text() + "\n# an edit\n")
            rows.append((f"edited {args.edit}.py", run_child(copy, base)))
        print(f"{'process':<22} {'wall s':>7} {'CPU s':>6} {'import s':>9} {'1st call s':>11} "
              f"{'hits':>5} {'misses':>6}  cache folder")
        for label, row in rows:
            print(f"{label:<22} {row['wall_s']:7.2f} {row['cpu_s']:6.2f} {row['import_s']:9.2f} "
                  f"{row['first_call_s']:11.2f} {row['hits']:5d} {row['misses']:6d}  "
                  f"{Path(row['folder']).name}")


if __name__ == "__main__":
    main()
