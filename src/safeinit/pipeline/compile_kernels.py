"""Compile every numba kernel of the package once, into the shared cache, before parallel jobs.

A fresh clone has an empty numba cache (``safeinit.core.codedeps.numba_cache_dir``): without this,
the first jobs of a run (two value grids, then the data shards, the evaluation cells, the
selectors) each compile the same kernels at the same time, which costs several CPU minutes in a
full rebuild. The workflow's ``onstart:`` handler (``workflow/rules/common.smk``) calls
:func:`compile_before_jobs` before any job starts. It starts ``python -m
safeinit.pipeline.compile_kernels``, whose :func:`compile_kernels_once` runs :func:`compile_kernels` for
its two :data:`GROUPS` side by side (one per core of a 2-core machine). Each group runs its
kernels on a tiny problem through the same public functions and argument types as the pipeline:
a 9^3 value grid, a few simulated runs with and without recording, one and two safety levels,
the interaction and set features, the compiled set network and tree ensemble, the fixed-order
linear layer forward and backward. A config with a disturbance adds the third group,
:data:`DISTURBED_GROUP` (the disturbed simulation kernel and the robust solver). Then :data:`MARKER`,
which lists the groups compiled, is written into the cache folder.

A warm cache (the marker present) costs one interpreter start; a kernel edit names another
cache folder (``codedeps``), so the next run compiles again. ``SAFEINIT_COMPILE_FIRST=0`` skips
it (for a cluster whose compute nodes have another CPU than the node that runs Snakemake:
numba's cache is keyed by the CPU, so the nodes compile their own).

    python -m safeinit.pipeline.compile_kernels [--force] [--group GROUP]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from safeinit.core.specs import SolverOptions

MARKER = "compiled.json"
SKIP_VARIABLE = "SAFEINIT_COMPILE_FIRST"


GROUPS = ("grid_and_simulation", "features_and_networks")
#: compiled only for a configuration that uses it (``simulation.disturbance`` or
#: ``value_grid.disturbance``): the disturbed simulation kernel and the robust solver double the
#: compile time of ``grid_and_simulation`` (measured: 36 s -> 69 s of CPU on an AMD EPYC), which
#: a nominal run should not pay
DISTURBED_GROUP = "disturbed"
ALL_GROUPS = GROUPS + (DISTURBED_GROUP,)


def _tiny_scene():
    """Three runs of four vehicles on a circle of 10 m, heading to the opposite side."""
    import numpy as np

    angles = np.array([0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi])
    starts = np.stack([10 * np.cos(angles), 10 * np.sin(angles), angles + np.pi], axis=-1)
    states = np.repeat(starts[None], 3, axis=0)
    return states, -states[..., :2]


def _analytic_grid():
    """A 9^3 :class:`~safeinit.reach.value_grid.ValueGrid` of ``V = |(x, y)| - 4`` (no solve)."""
    import numpy as np

    from safeinit.reach.value_grid import ValueGrid

    axis = np.linspace(-25.0, 25.0, 9)
    psi = np.linspace(-np.pi, np.pi, 9, endpoint=False)
    X, Y, _ = np.meshgrid(axis, axis, psi, indexing="ij")
    values = np.sqrt(X * X + Y * Y) - 4.0
    gradient = np.stack(np.gradient(values, axis, axis, psi[1] - psi[0]), axis=-1)
    return ValueGrid(axis, axis, psi, values, gradient, {"speed": 6.0, "danger_radius": 4.0})


def compile_kernels(group: str) -> dict[str, float]:
    """Run the kernels of one of :data:`GROUPS` once on a tiny problem; return the seconds each
    part took. The groups share only small callees (the value interpolation), so they compile
side by side."""
    import numpy as np

    seconds: dict[str, float] = {}

    def timed(name, work):
        start = time.perf_counter()
        result = work()
        seconds[name] = round(time.perf_counter() - start, 3)
        return result

    states, goals = _tiny_scene()
    if group == "grid_and_simulation":
        from safeinit.reach.dynamics import wrap_angle
        from safeinit.reach.hj_solver import solve_value_grid
        from safeinit.sim.simulator import SimulationParams, simulate
        from safeinit.core.mismatch import Disturbance

        grid = timed("value_grid", lambda: solve_value_grid(
            6.0, 4.0, options=SolverOptions(n_points=(9, 9, 9), tolerance=1.0, time_limit=40.0),
            threads=1))

        def simulations():
            for levels in ((1.5,), (1.5, 3.0)):
                params = SimulationParams(6.0, 4.0, thresholds=levels, t_max=2.0)
                simulate(states, goals, grid, params)
                simulate(states, goals, grid, params, record=True)
            grid.lookup(np.zeros((2, 3)))
            for shape in ((), (2,), (2, 2), (2, 2, 2)):  # called from numpy code on arrays too
                wrap_angle(np.zeros(shape) if shape else 0.0)

        timed("simulation", simulations)
        return seconds
    if group == DISTURBED_GROUP:
        from safeinit.core.mismatch import Disturbance
        from safeinit.reach.hj_solver import solve_value_grid
        from safeinit.sim.simulator import SimulationParams, simulate

        grid = timed("robust_value_grid", lambda: solve_value_grid(
            6.0, 4.0, disturbance={"turn_rate": 0.2}, threads=1,
            options=SolverOptions(n_points=(9, 9, 9), tolerance=1.0, time_limit=40.0)))

        def disturbed_simulations():
            seeds = np.arange(len(states))
            for levels in ((1.5,), (1.5, 3.0)):
                params = SimulationParams(6.0, 4.0, thresholds=levels, t_max=2.0,
                                          disturbance=Disturbance("ou", 0.2, 1.0, 0.05, 0.1,
                                                                  0.01, 1, False))
                simulate(states, goals, grid, params, run_seeds=seeds)
                simulate(states, goals, grid, params, record=True, run_seeds=seeds)
            simulate(states, goals, grid, params.replace(disturbance=Disturbance(
                d_max=0.2, adversarial=True)), run_seeds=seeds)

        timed("disturbed_simulation", disturbed_simulations)
        return seconds
    if group != "features_and_networks":
        raise ValueError(f"group must be one of {ALL_GROUPS}, got {group!r}")
    from safeinit.features.interaction import InteractionParams, interaction_features
    from safeinit.features.set_features import SetFeatureParams, set_feature_matrix
    from safeinit.models.set_network import SetNetworkRanker
    from safeinit.models.set_scoring import compile_set_network, row_scores, scene_scores
    from safeinit.models.mlp import TorchMLPClassifier
    from safeinit.models.tree_scoring import compile_ensemble, predict_p1

    grid = _analytic_grid()
    timed("interaction_features", lambda: interaction_features(
        states, goals, grid, InteractionParams(6.0, 4.0)))

    def set_network():
        params = SetFeatureParams(6.0, 4.0)
        X = np.concatenate([set_feature_matrix(states, goals, grid, params)] * 4)
        y = np.array([0, 1] * (len(X) // 2))
        model = SetNetworkRanker(hidden_units=4, edge_units=3, epochs=1, batch_groups=4,
                                 random_state=0).fit(X, y, np.repeat(np.arange(len(X) // 2), 2))
        compiled = compile_set_network(model)
        row_scores(compiled, X, states.shape[1])
        scene_scores(compiled, states, goals, grid, params)

    timed("set_network", set_network)

    def trees():
        from sklearn.ensemble import HistGradientBoostingClassifier

        rng = np.random.default_rng(0)
        X = rng.normal(size=(40, 3))
        model = HistGradientBoostingClassifier(max_iter=2, random_state=0)
        predict_p1(compile_ensemble(model.fit(X, X[:, 0] > 0)), X)

    timed("tree_scoring", trees)
    timed("mlp", lambda: TorchMLPClassifier(hidden_units=3, epochs=1).fit(
        np.arange(16.0).reshape(8, 2), [0, 1] * 4))
    return seconds


def dispatcher_cache_counts() -> tuple[int, int]:
    """``(hits, misses)`` of numba's cache over the compiled functions of the loaded safeinit
    modules (their dispatchers' ``stats``): a miss is a compilation in this process."""
    hits = misses = 0
    for name, module in list(sys.modules.items()):
        if not name.startswith("safeinit."):
            continue
        for value in vars(module).values():
            stats = getattr(value, "stats", None)
            if stats is not None and hasattr(stats, "cache_hits") and value.__module__ == name:
                hits += sum(stats.cache_hits.values())
                misses += sum(stats.cache_misses.values())
    return hits, misses


def uses_disturbance(config) -> bool:
    """Whether a validated config simulates or solves with a disturbance (then the
    :data:`DISTURBED_GROUP` is compiled too): its own, or the worlds and robust grid of a
    ``robust`` section."""
    return (config["simulation"].get("disturbance") is not None
            or float(config["value_grid"]["disturbance"]["turn_rate"]) > 0.0
            or config.get("robust") is not None)


def compile_before_jobs(disturbed: bool = False) -> None:
    """The workflow's ``onstart:``: ``python -m safeinit.pipeline.compile_kernels`` in a fresh
    interpreter, which imports the safeinit (and so finds the cache folder) that the jobs import;
    with a warm cache it returns at once. ``disturbed``: also the :data:`DISTURBED_GROUP`.
    Skipped with ``SAFEINIT_COMPILE_FIRST=0``."""
    if os.environ.get(SKIP_VARIABLE, "1") == "0":
        return
    subprocess.run([sys.executable, "-m", "safeinit.pipeline.compile_kernels"]
                   + (["--disturbed"] if disturbed else []), check=True)


def compile_kernels_once(force: bool = False, log=print, disturbed: bool = False) -> Path | None:
    """Compile the kernels unless the cache folder's :data:`MARKER` lists them (or
    ``SAFEINIT_COMPILE_FIRST=0``): the :data:`GROUPS` (and with ``disturbed`` the
    :data:`DISTURBED_GROUP`) that the marker does not list, each in a fresh interpreter, side by
    side (the pinned environment, not the caller's), then the marker. Returns the marker's path
    (None when skipped)."""
    from safeinit.core.codedeps import numba_cache_dir
    from safeinit.core.io import read_json, write_json_atomic

    if os.environ.get(SKIP_VARIABLE, "1") == "0":
        return None
    marker = numba_cache_dir() / MARKER
    wanted = GROUPS + ((DISTURBED_GROUP,) if disturbed else ())
    done = {}
    if marker.exists() and not force:
        # a marker covers the nominal groups (it is written after them) and the groups it lists
        done = {group: {} for group in GROUPS}
        try:
            done.update(read_json(marker).get("seconds", {}))
        except Exception:  # noqa: BLE001 - a marker without a readable list: the nominal groups
            pass
    groups = [group for group in wanted if group not in done]
    if not groups:
        return marker
    log(f"safeinit: compiling the numba kernels once into {marker.parent} ({', '.join(groups)})")
    start = time.perf_counter()
    workers = [subprocess.Popen([sys.executable, "-m", "safeinit.pipeline.compile_kernels", "--group",
                                 group], stdout=subprocess.PIPE, text=True) for group in groups]
    seconds = dict(done)
    for group, worker in zip(groups, workers):
        out, _ = worker.communicate()
        if worker.returncode != 0:
            raise RuntimeError(f"compiling the numba kernels ({group}) failed with exit code "
                               f"{worker.returncode}; run python -m safeinit.pipeline.compile_kernels "
                               f"--group {group} to see why")
        seconds[group] = json.loads(out.strip().splitlines()[-1])
    total = round(time.perf_counter() - start, 3)
    marker.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(marker, {"seconds": seconds, "wall_seconds": total})
    log(f"safeinit: compiled the numba kernels in {total:.1f} s")
    return marker


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="safeinit compile-kernels", description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--force", action="store_true",
                        help="compile (load, where cached) even when the marker exists")
    parser.add_argument("--group", choices=ALL_GROUPS, default=None,
                        help="compile one group here and print its seconds as JSON (default: "
                             "the groups side by side, then the marker)")
    parser.add_argument("--disturbed", action="store_true",
                        help=f"also the group {DISTURBED_GROUP!r} (a config with a disturbance)")
    args = parser.parse_args(argv)
    if args.group is not None:
        print(json.dumps(compile_kernels(args.group)))
        return
    marker = compile_kernels_once(force=args.force, disturbed=args.disturbed,
                                  log=lambda line: print(line, file=sys.stderr))
    if marker is None:
        print(f"{SKIP_VARIABLE}=0: nothing compiled", file=sys.stderr)


if __name__ == "__main__":
    main()
