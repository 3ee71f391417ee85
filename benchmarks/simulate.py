"""Batch simulator throughput: runs/s and vehicle-steps/s per team size and thread count.

Scenario (docs/method.md section 4, without the neighbourhood box): N vehicles on the circle of radius
``10 + 2 (N - 3)`` heading to the centre, origin jitter +-1 m / +-pi/10, goals the antipodal
points by a uniformly random permutation that never sends a vehicle to its own start.  Setting
v=6, R_c=4 with the config's defaults (assignment controller, threshold 1.5, dt 0.1, t_max 40),
value grid 101^3 on [-25, 25]^2 (solved once and cached, see ``--grid-cache``).

A vehicle-step is one vehicle flying during one step (the sum over runs of the flying vehicles
per step): the unit of work of the controller.  For each N it prints, per thread count, the
best of ``--repeat`` timings, and the share of single-thread time spent in the two parts of the
controller, measured by replaying every recorded step of the same runs through the compiled
functions alone: pairwise value lookups (:func:`~safeinit.sim.controller.pair_values`) and the
assignment integer program (:func:`~safeinit.sim.assignment.assign_avoiders_nb`).

    python benchmarks/simulate.py [--sizes 3 4 5 6 8 10] [--threads 1 2] [--runs 2000]
                                  [--repeat 3] [--grid-cache /tmp/safeinit_bench]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from safeinit.sim.assignment import assign_avoiders_nb  # noqa: E402
from safeinit.sim.controller import conflict_radius, controller_params, pair_values  # noqa: E402
from safeinit.reach.hj_solver import solve_value_grid  # noqa: E402
from safeinit.sim.scenarios import ScenarioParams, draw_scenarios  # noqa: E402
from safeinit.sim.simulator import SimulationParams, simulate  # noqa: E402
from safeinit.reach.value_grid import load_value_grid, save_value_grid  # noqa: E402

SPEED, DANGER_RADIUS, GRID_POINTS = 6.0, 4.0, 101


def cached_grid(cache_dir: Path):
    """The 101^3 (v=6, R_c=4) grid, solved once and kept in ``cache_dir``."""
    path = cache_dir / f"grid_v6_r4_{GRID_POINTS}.npz"
    if path.exists():
        return load_value_grid(path, expected={"speed": SPEED, "danger_radius": DANGER_RADIUS})
    print(f"solving the {GRID_POINTS}^3 value grid once (a few minutes) -> {path}", flush=True)
    grid = solve_value_grid(SPEED, DANGER_RADIUS, n_points=(GRID_POINTS,) * 3, threads=2)
    cache_dir.mkdir(parents=True, exist_ok=True)
    save_value_grid(path, grid)
    return grid


def circle_scenario(rng: np.random.Generator, n: int, runs: int):
    """Jittered starts on the nominal circle and permuted antipodal goals (module docstring):
    the original proposed starts of METHOD section 4, without the box draw."""
    scenarios = draw_scenarios(rng, n, runs, ScenarioParams())
    return scenarios.original_states, scenarios.goals


@njit(cache=True)
def _replay_pair_values(states, flying, control, values_out):
    """Pair values of every recorded step (``states[K, N, 3]``) into ``values_out[K, N, N]``;
    ``control`` a :class:`~safeinit.sim.controller.ControllerParams`."""
    n = states.shape[1]
    turns = np.empty((n, n))
    for k in range(states.shape[0]):
        pair_values(states[k], flying[k], control, values_out[k], turns)


@njit(cache=True)
def _replay_assignment(values, previous, levels, keep_first, prefer_positive):
    """Solve the assignment of every recorded step; returns a checksum so nothing is elided."""
    total = 0
    for k in range(values.shape[0]):
        total += assign_avoiders_nb(values[k], levels, previous[k], keep_first, prefer_positive).sum()
    return total


def best_time(fn, repeat):
    times = []
    for _ in range(repeat):
        started = time.perf_counter()
        fn()
        times.append(time.perf_counter() - started)
    return min(times)


def controller_shares(states, goals, grid, params, single_thread_seconds):
    """Share of single-thread simulation time spent in pair values and in the assignment."""
    rec = simulate(states, goals, grid, params, record=True, threads=1)
    # every simulated step: state at its start, flying mask, and the previous step's partners
    steps_mask = np.arange(params.n_steps)[None, :] < rec.steps[:, None]
    step_states = np.ascontiguousarray(rec.states[:, :-1][steps_mask])
    step_flying = np.ascontiguousarray(rec.flying[:, :-1][steps_mask])
    previous = np.full_like(rec.partners, -1)
    previous[:, 1:] = rec.partners[:, :-1]
    step_previous = np.ascontiguousarray(previous[steps_mask])
    values = np.empty(step_states.shape[:2] + (step_states.shape[1],))
    levels = np.asarray(params.thresholds)
    keep_first = params.objective_order == "keep_first"
    control = controller_params(params, grid.table, grid.axes_spec,
                                conflict_radius(grid, params.thresholds))  # as the simulator does

    def lookups():
        _replay_pair_values(step_states, step_flying, control, values)

    def assignment():
        _replay_assignment(values, step_previous, levels, keep_first,
                           params.prefer_positive_avoider)

    lookups()
    assignment()  # compile
    t_lookup = best_time(lookups, 3)
    t_assign = best_time(assignment, 3)
    return t_lookup / single_thread_seconds, t_assign / single_thread_seconds, len(step_states)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[3, 4, 5, 6, 8, 10])
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--runs", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--seed", type=int, default=2021)
    parser.add_argument("--grid-cache", type=Path, default=Path("/tmp/safeinit_bench"))
    args = parser.parse_args(argv)

    grid = cached_grid(args.grid_cache)
    params = SimulationParams(SPEED, DANGER_RADIUS)
    print(f"grid {grid.shape}, controller {params.controller}, thresholds {params.thresholds}, "
          f"dt {params.dt}, runs per N {args.runs}, best of {args.repeat}")
    header = (f"{'N':>2} {'thr':>3} {'runs/s':>10} {'veh-steps/s':>12} {'success':>8} "
              f"{'lookup%':>8} {'assign%':>8}")
    print(header)
    for n in args.sizes:
        states, goals = circle_scenario(np.random.default_rng([args.seed, n]), n, args.runs)
        simulate(states[:4], goals[:4], grid, params)  # compile / load the cached kernel
        single = None
        for threads in args.threads:
            result = simulate(states, goals, grid, params, threads=threads)
            seconds = best_time(lambda: simulate(states, goals, grid, params, threads=threads),
                                args.repeat)
            if threads == 1:
                single = seconds
            vehicle_steps = int(result.vehicle_steps.sum())
            shares = ""
            if threads == args.threads[-1]:
                if single is None:
                    single = best_time(lambda: simulate(states, goals, grid, params, threads=1), 1)
                lookup, assign, _ = controller_shares(states, goals, grid, params, single)
                shares = f"{100 * lookup:7.1f}% {100 * assign:7.1f}%"
            print(f"{n:>2} {threads:>3} {args.runs / seconds:>10.0f} {vehicle_steps / seconds:>12.3g} "
                  f"{result.success.mean():>8.3f} {shares}", flush=True)
    print("lookup% / assign%: share of single-thread time in pair-value lookups / the assignment")


if __name__ == "__main__":
    main()
