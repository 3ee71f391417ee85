"""The exact assignment solver's time per call against N: worst cases and recorded conflict graphs.

Two families of instances of :func:`safeinit.sim.assignment.assign_avoiders_nb` (the compiled exact
branch-and-bound that the simulator calls every step), each case one batch of calls (unit:
calls; per call = 1 / throughput):

* ``worst/N<n>/<values>/levels<L>/prefer<P>`` -- every pair in conflict (a complete conflict
  graph, one component of N), ``worst_calls`` instances with (a) all values tied (``V_ij = 0.5``
  for every ordered pair: every direction scores the same, so the bound prunes least), (b) tied
  values in two levels (1.5, 3.0 m) and (c) random values in ``[-1, 1.4]`` m; each with a random
  previous assignment, and with and without ``prefer_positive_avoider``;
* ``recorded/N<n>/prefer<P>`` -- the conflict graphs that simulations produce: ``runs`` runs of
  METHOD sections 4 and 5 (nominal circle ``10 + 2 (N - 3)``, origin jitter, one box draw,
  permuted antipodal goals) simulated with the default controller on the value grid ``grid``
  (a finished run's; ``grid_points`` solves and caches one of that size instead), every step's
  pairwise values and previous partners recorded and replayed through the solver alone (unit:
  steps; calls that find no conflict return at once); ``.../conflict_steps`` the steps with a
  conflict only. Figures: the runs' success share, the share of steps with a conflict and the
  largest conflict component seen.
"""

from __future__ import annotations

from safeinit.sim.assignment import NONE
from safeinit.sim.assignment import conflict_matrix
from safeinit.sim.scenarios import ScenarioParams
from safeinit.sim.scenarios import training_runs
from safeinit.sim.simulator import SimulationParams

from _common import Case, Workload, cached_grid, record_steps, replay_assignment, stored_grid

# after safeinit, which pins the CPU kernels of numpy and torch before they load
import numpy as np

PARAMETERS = {"worst_sizes": list(range(2, 13)), "worst_calls": 200, "recorded_sizes": [6, 7, 8, 9, 10],
              "runs": 300, "seed": 2021, "grid": "results/value_grids/v6_r4.npz",
              "grid_points": None, "grid_cache": "/tmp/safeinit_bench"}
QUICK = {"worst_sizes": [2, 4, 6], "worst_calls": 50, "recorded_sizes": [4], "runs": 30,
         "grid_points": 31}
#: (values, levels, prefer_positive_avoider) of the worst-case instances
WORST_KINDS = [("tied", (1.5,), False), ("tied", (1.5,), True), ("tied", (1.5, 3.0), True),
               ("random", (1.5,), False), ("random", (1.5,), True)]


def worst_instances(rng, n, kind, count):
    """``count`` complete-conflict instances of ``n`` vehicles: values and previous partners."""
    if kind == "random":
        values = rng.uniform(-1.0, 1.4, size=(count, n, n))
    else:
        values = np.full((count, n, n), 0.5)
    previous = rng.integers(-1, n, size=(count, n))
    previous[previous == np.arange(n)] = NONE
    return values, previous


def largest_component(danger) -> int:
    """Size of the largest connected component of a conflict graph ``danger[N, N]``."""
    seen, best = set(), 1
    for root in range(len(danger)):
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


def solver_batch(values, levels, previous, prefer) -> Workload:
    """The solver on every instance of ``values[K, N, N]`` (keep-first objective order)."""
    levels = np.asarray(levels, dtype=np.float64)
    return Workload(call=lambda: replay_assignment(values, levels, previous, True, prefer),
                    units={"calls": len(values)})


def cases(params: dict) -> list[Case]:
    found = []
    for n in params["worst_sizes"]:
        for index, (kind, levels, prefer) in enumerate(WORST_KINDS):
            def prepare(n=n, index=index, kind=kind, levels=levels, prefer=prefer):
                rng = np.random.default_rng([params["seed"], n, index])
                values, previous = worst_instances(rng, n, kind, params["worst_calls"])
                return solver_batch(values, levels, previous, prefer)
            config = {"n_vehicles": n, "values": kind, "levels": list(levels),
                      "prefer_positive_avoider": prefer, "calls": params["worst_calls"],
                      "seed": params["seed"]}
            found.append(Case(f"worst/N{n}/{kind}/levels{len(levels)}/prefer{prefer}", "calls",
                              config, prepare))

    recordings = {}

    def recording(n, prefer):
        """Recorded steps of (N, prefer) with their conflict mask, made once for both cases."""
        if (n, prefer) not in recordings:
            grid = (cached_grid("v6_r4", params["grid_points"], params["grid_cache"])
                    if params["grid_points"] else stored_grid(params["grid"]))
            sim = SimulationParams(float(grid.metadata["speed"]),
                                   float(grid.metadata["danger_radius"]), thresholds=(1.5,),
                                   prefer_positive_avoider=prefer)
            states, goals = training_runs(np.random.default_rng([params["seed"], n]), n,
                                          params["runs"], ScenarioParams())
            steps = record_steps(states, goals, grid, sim)
            off_diagonal = ~np.eye(n, dtype=bool)
            conflict = np.array([(np.minimum(v, v.T) <= 1.5)[off_diagonal].any()
                                 for v in steps.values])
            largest = max((largest_component(conflict_matrix(v, np.asarray((1.5,))))
                           for v in steps.values[conflict]), default=0)
            figures = {"success": steps.success, "steps": len(steps.values),
                       "conflict_share": float(conflict.mean()), "largest_component": largest}
            recordings[n, prefer] = steps, conflict, figures
        return recordings[n, prefer]

    for n in params["recorded_sizes"]:
        for prefer in (False, True):
            def all_steps(n=n, prefer=prefer):
                steps, _, figures = recording(n, prefer)
                batch = solver_batch(steps.values, (1.5,), steps.previous, prefer)
                return Workload(batch.call, {"steps": len(steps.values)},
                                figures=lambda _: figures)

            def conflict_steps(n=n, prefer=prefer):
                steps, conflict, _ = recording(n, prefer)
                batch = solver_batch(steps.values[conflict], (1.5,), steps.previous[conflict],
                                     prefer)
                return Workload(batch.call, {"conflict_steps": int(conflict.sum())})
            config = {"n_vehicles": n, "prefer_positive_avoider": prefer, "runs": params["runs"],
                      "seed": params["seed"], "levels": [1.5],
                      "grid": f"solved {params['grid_points']}^3 v6_r4"
                      if params["grid_points"] else params["grid"]}
            found.append(Case(f"recorded/N{n}/prefer{prefer}", "steps", config, all_steps))
            found.append(Case(f"recorded/N{n}/prefer{prefer}/conflict_steps", "conflict_steps",
                              config, conflict_steps))
    return found
