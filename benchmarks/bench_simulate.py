"""Batch simulator throughput: simulations/s and vehicle-steps/s per team size and thread count.

Scenario (docs/method.md section 4, without the neighbourhood box): N vehicles on the circle of
radius ``10 + 2 (N - 3)`` heading to the centre, origin jitter +-1 m / +-pi/10, goals the
antipodal points by a uniformly random permutation that never sends a vehicle to its own start.
Setting v6_r4 (v = 6 m/s, R_c = 4 m) with the config's defaults (assignment controller,
threshold 1.5, dt 0.1 s, t_max 40 s), value grid ``grid_points``^3 on [-25, 25]^2 (solved once
and kept in ``grid_cache``).

A vehicle-step is one vehicle flying during one step (the sum over runs of the flying vehicles
per step): the unit of work of the controller. Cases:

* ``N<n>/threads<t>``: one ``simulate`` call of ``runs`` runs on ``t`` threads (unit:
  simulations; also vehicle-steps; figure: the success share);
* ``N<n>/pair_values`` and ``N<n>/assignment`` (``controller_split``): every recorded step of
  the same runs replayed through the two parts of the controller alone, on one thread: the
  pairwise value lookups as the kernel makes them (:func:`~safeinit.sim.controller.heading_trig`,
  then :func:`~safeinit.sim.controller.pair_values_seen`) and the assignment integer
  program (:func:`~safeinit.sim.assignment.assign_avoiders_nb`) (unit: steps); reported as a share
  of ``N<n>/threads1``'s time.
"""

from __future__ import annotations

import functools

from safeinit.sim.scenarios import ScenarioParams
from safeinit.sim.scenarios import draw_scenarios
from safeinit.sim.simulator import SimulationParams
from safeinit.sim.simulator import simulate

from _common import ALREADY_WARM, Case, Workload, cached_grid, controller_of, record_steps
from _common import replay_assignment, replay_pair_values

# after safeinit, which pins the CPU kernels of numpy and torch before they load
import numpy as np

SETTING = "v6_r4"
PARAMETERS = {"sizes": [3, 4, 5, 6, 8, 10], "threads": [1, 2], "runs": 2000, "seed": 2021,
              "grid_points": 101, "grid_cache": "/tmp/safeinit_bench", "controller_split": True}
QUICK = {"sizes": [3], "threads": [1], "runs": 200, "grid_points": 31}


def circle_scenario(rng: np.random.Generator, n: int, runs: int):
    """Jittered starts on the nominal circle and permuted antipodal goals (module docstring):
    the original proposed starts of METHOD section 4, without the box draw."""
    scenarios = draw_scenarios(rng, n, runs, ScenarioParams())
    return scenarios.original_states, scenarios.goals


def cases(params: dict) -> list[Case]:
    sim = SimulationParams(6.0, 4.0)

    def grid_of():
        return cached_grid(SETTING, params["grid_points"], params["grid_cache"])

    def scenario(n):
        return circle_scenario(np.random.default_rng([params["seed"], n]), n, params["runs"])

    def batch(n, threads):
        def prepare():
            grid, (states, goals) = grid_of(), scenario(n)
            result = simulate(states, goals, grid, sim, threads=threads)  # compiles, counts
            return Workload(
                call=functools.partial(simulate, states, goals, grid, sim, threads=threads),
                units={"simulations": len(states),
                       "vehicle_steps": float(result.vehicle_steps.sum())},
                warm_up=ALREADY_WARM,
                figures=lambda r: {"success": float(r.success.mean())})
        return prepare

    def controller_part(n, part):
        def prepare():
            grid, (states, goals) = grid_of(), scenario(n)
            steps = record_steps(states, goals, grid, sim)
            if part == "pair_values":
                call = functools.partial(replay_pair_values, steps.states, steps.flying,
                                         controller_of(grid, sim), np.empty_like(steps.values))
            else:
                call = functools.partial(replay_assignment, steps.values,
                                         np.asarray(sim.thresholds, dtype=np.float64),
                                         steps.previous, sim.objective_order == "keep_first",
                                         sim.prefer_positive_avoider)
            return Workload(call=call, units={"steps": len(steps.states)})
        return prepare

    found = []
    for n in params["sizes"]:
        config = {"setting": SETTING, "n_vehicles": n, "runs": params["runs"],
                  "seed": params["seed"], "grid_points": params["grid_points"],
                  "controller": sim.controller, "thresholds": list(sim.thresholds), "dt": sim.dt}
        for threads in params["threads"]:
            found.append(Case(f"N{n}/threads{threads}", "simulations",
                              {**config, "threads": threads}, batch(n, threads)))
        if params["controller_split"]:
            for part in ("pair_values", "assignment"):
                found.append(Case(f"N{n}/{part}", "steps", {**config, "threads": 1, "part": part},
                                  controller_part(n, part), share_of=f"N{n}/threads1"))
    return found
