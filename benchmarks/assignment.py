"""The exact assignment solver's time per call against N: worst cases and recorded conflict graphs.

Two families of instances of :func:`safeinit.sim.assignment.assign_avoiders_nb` (the compiled exact
branch-and-bound that the simulator calls every step):

* **worst case** -- every pair in conflict (a complete conflict graph, one component of N), with
  (a) all values tied (``V_ij = 0.5`` for every ordered pair: every direction scores the same, so
  the bound prunes least), (b) tied values in two levels (1.5, 3.0) and (c) random values in
  ``[-1, 1.4]``; each with a random previous assignment, and with and without
  ``prefer_positive_avoider``;
* **recorded** -- the conflict graphs that simulations produce: runs of METHOD section 4 and 5
  (nominal circle ``10 + 2 (N - 3)``, origin jitter, one box draw, permuted antipodal goals)
  simulated with the default controller, every step's pairwise values and previous partners
  recorded and replayed through the solver alone; reported per step (calls that find no
  conflict return at once) and per step with a conflict, with the largest component seen.

Each figure is the best of ``--repeat`` timings of a batch of calls, divided by the calls.

    python benchmarks/assignment.py [--worst 2 3 ... 12] [--recorded 6 7 8 9 10] [--runs 300]
                                    [--grid results/value_grids/v6_r4.npz] [--budget 20]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from safeinit.sim.assignment import NONE, assign_avoiders_nb, conflict_matrix  # noqa: E402
from safeinit.sim.controller import conflict_radius, controller_params, pair_values  # noqa: E402
from safeinit.sim.scenarios import ScenarioParams, training_runs  # noqa: E402
from safeinit.sim.simulator import SimulationParams, simulate  # noqa: E402
from safeinit.reach.value_grid import load_value_grid  # noqa: E402


@njit(cache=True)
def _solve_all(values, levels, previous, keep_first, prefer_positive):
    """Solve instance ``k`` of ``values[K, N, N]`` for every k; a checksum keeps calls alive."""
    total = 0
    for k in range(values.shape[0]):
        total += assign_avoiders_nb(values[k], levels, previous[k], keep_first,
                                    prefer_positive).sum()
    return total


def time_per_call(values, levels, previous, prefer_positive, repeat):
    """Best-of-``repeat`` seconds per call over the batch ``values[K, N, N]``."""
    levels = np.asarray(levels, dtype=np.float64)
    _solve_all(values[:1], levels, previous[:1], True, prefer_positive)  # compile
    best = np.inf
    for _ in range(repeat):
        started = time.perf_counter()
        _solve_all(values, levels, previous, True, prefer_positive)
        best = min(best, time.perf_counter() - started)
    return best / len(values)


def worst_instances(rng, n, kind, count):
    """``count`` complete-conflict instances of ``n`` vehicles: values and previous partners."""
    if kind == "random":
        values = rng.uniform(-1.0, 1.4, size=(count, n, n))
    else:
        values = np.full((count, n, n), 0.5)
    previous = rng.integers(-1, n, size=(count, n))
    previous[previous == np.arange(n)] = NONE
    return values, previous


def worst_case(sizes, repeat, budget, seed):
    print("worst case: every pair in conflict (one component of N)")
    print(f"{'N':>3} {'values':>12} {'levels':>9} {'prefer+':>7} {'calls':>6} {'s/call':>10}")
    rng = np.random.default_rng(seed)
    warm_values, warm_previous = worst_instances(rng, 2, "tied", 1)
    _solve_all(warm_values, np.asarray((1.5,)), warm_previous, True, False)  # compile
    cases = [("tied 0.5", (1.5,), False), ("tied 0.5", (1.5,), True),
             ("tied 0.5", (1.5, 3.0), True), ("random", (1.5,), False),
             ("random", (1.5,), True)]
    exploded = set()
    for n in sizes:
        for kind, levels, prefer in cases:
            key = (kind, levels, prefer)
            if key in exploded:
                print(f"{n:>3} {kind:>12} {str(levels):>9} {str(prefer):>7} {'-':>6} "
                      f"{'skipped (previous N over budget)':>10}")
                continue
            values, previous = worst_instances(rng, n, "random" if kind == "random" else "tied", 1)
            started = time.perf_counter()
            _solve_all(values, np.asarray(levels), previous, True, prefer)
            first = time.perf_counter() - started
            calls = int(max(1, min(200, budget / max(first, 1e-6) / max(repeat, 1) / 4)))
            values, previous = worst_instances(rng, n, "random" if kind == "random" else "tied",
                                               calls)
            seconds = time_per_call(values, levels, previous, prefer, repeat if first < 1 else 1)
            print(f"{n:>3} {kind:>12} {str(levels):>9} {str(prefer):>7} {calls:>6} "
                  f"{seconds:>10.3g}", flush=True)
            if seconds * 20 > budget:  # the next N would take far longer: stop this family
                exploded.add(key)


def recorded_steps(grid, n, runs, seed, params):
    """Pairwise values ``[K, N, N]`` and previous partners ``[K, N]`` of every simulated step."""
    states, goals = training_runs(np.random.default_rng([seed, n]), n, runs, ScenarioParams())
    rec = simulate(states, goals, grid, params, record=True)
    steps_mask = np.arange(params.n_steps)[None, :] < rec.steps[:, None]
    step_states = np.ascontiguousarray(rec.states[:, :-1][steps_mask])
    step_flying = np.ascontiguousarray(rec.flying[:, :-1][steps_mask])
    previous = np.full_like(rec.partners, NONE)
    previous[:, 1:] = rec.partners[:, :-1]
    step_previous = np.ascontiguousarray(previous[steps_mask])
    values = np.empty((len(step_states), n, n))
    turns = np.empty((n, n))
    control = controller_params(params, grid.table, grid.axes_spec,
                                conflict_radius(grid, params.thresholds))
    for k in range(len(step_states)):
        pair_values(step_states[k], step_flying[k], control, values[k], turns)
    return values, step_previous, rec.success.mean()


def largest_component(danger):
    """Size of the largest connected component of a conflict graph ``danger[N, N]``."""
    n = len(danger)
    seen, best = set(), 1
    for root in range(n):
        if root in seen or not danger[root].any():
            continue
        stack, size = [root], 0
        seen.add(root)
        while stack:
            v = stack.pop()
            size += 1
            for u in np.flatnonzero(danger[v]):
                if u not in seen:
                    seen.add(u)
                    stack.append(u)
        best = max(best, size)
    return best


def recorded(sizes, grid_path, runs, repeat, seed):
    grid = load_value_grid(grid_path)
    speed, radius = float(grid.metadata["speed"]), float(grid.metadata["danger_radius"])
    print(f"\nrecorded: {runs} runs per N, setting v={speed:g} R_c={radius:g}, grid {grid.shape}")
    print(f"{'N':>3} {'prefer+':>7} {'success':>8} {'steps':>8} {'conflict%':>9} "
          f"{'max comp':>8} {'s/step':>10} {'s/conflict step':>15}")
    levels = (1.5,)
    for n in sizes:
        for prefer in (False, True):
            params = SimulationParams(speed, radius, thresholds=levels,
                                      prefer_positive_avoider=prefer)
            values, previous, success = recorded_steps(grid, n, runs, seed, params)
            lv = np.asarray(levels, dtype=np.float64)
            in_conflict = np.array([(np.minimum(v, v.T) <= lv.max())[~np.eye(n, dtype=bool)].any()
                                    for v in values])
            comp = max((largest_component(conflict_matrix(v, lv)) for v in values[in_conflict]),
                       default=0)
            per_step = time_per_call(values, levels, previous, prefer, repeat)
            per_conflict = time_per_call(values[in_conflict], levels, previous[in_conflict],
                                         prefer, repeat) if in_conflict.any() else float("nan")
            print(f"{n:>3} {str(prefer):>7} {success:>8.3f} {len(values):>8} "
                  f"{100 * in_conflict.mean():>8.1f}% {comp:>8} {per_step:>10.3g} "
                  f"{per_conflict:>15.3g}", flush=True)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worst", type=int, nargs="*", default=list(range(2, 13)))
    parser.add_argument("--recorded", type=int, nargs="*", default=[6, 7, 8, 9, 10])
    parser.add_argument("--runs", type=int, default=300)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--budget", type=float, default=20.0,
                        help="seconds a worst-case family may take per N before larger N are skipped")
    parser.add_argument("--seed", type=int, default=2021)
    parser.add_argument("--grid", type=Path,
                        default=Path(__file__).resolve().parents[1] / "results/value_grids/v6_r4.npz")
    args = parser.parse_args(argv)
    if args.worst:
        worst_case(args.worst, args.repeat, args.budget, args.seed)
    if args.recorded:
        recorded(args.recorded, args.grid, args.runs, args.repeat, args.seed)


if __name__ == "__main__":
    main()
