"""The pairwise guarantee under the adversarial disturbance, in the full simulator: two vehicles
that start with every pairwise value above the upper safety level never collide on the robust
grid (``value_grid.disturbance.turn_rate``) under the worst-case turn-rate disturbance at the
grid's bound (``simulation.disturbance.adversarial``), while the nominal grid does collide under
the same disturbance (the test can fail). docs/method.md, "Robust grid" and "Model mismatch"."""

import numpy as np
import pytest

from safeinit.core.mismatch import Disturbance
from safeinit.core.seeding import STAGE_EVALUATION, disturbance_seeds
from safeinit.core.specs import SolverOptions
from safeinit.reach.hj_solver import solve_value_grid
from safeinit.sim.simulator import SimulationParams, simulate
from safeinit.studies.three_vehicle import initial_min_value

SPEED, DANGER_RADIUS, W_MAX, D_MAX = 6.0, 4.0, 1.0, 0.2
#: the safe3 controller's two safety levels (config/safe3.yaml): the upper one settles who avoids
#: before the pair reaches the lower; one level of 1.5 m is too thin a buffer for a 0.1 s step
#: under the disturbance (measured, 41^3, 3000 runs: 20 violating runs on the robust grid with
#: one level, 0 with two levels, with one level of 3.0 or with dt = 0.05 s)
LEVELS = (1.5, 3.0)
RUNS = 10_000


def _pair_runs(grid, rng):
    """``RUNS`` two-vehicle runs within 18 m of each other, random headings, goals 80 m ahead,
    every pairwise value at the start above the upper level."""
    m = 6 * RUNS
    states = np.zeros((m, 2, 3))
    states[:, 1, :2] = rng.uniform(-18.0, 18.0, (m, 2))
    states[:, :, 2] = rng.uniform(-np.pi, np.pi, (m, 2))
    goals = states[:, :, :2] + 80.0 * np.stack([np.cos(states[:, :, 2]), np.sin(states[:, :, 2])], -1)
    value = initial_min_value(grid, states)
    keep = np.flatnonzero(np.isfinite(value) & (value > max(LEVELS)))[:RUNS]
    assert keep.size == RUNS
    return states[keep], goals[keep], keep


def _violating_runs(grid):
    states, goals, index = _pair_runs(grid, np.random.default_rng(5))
    params = SimulationParams(SPEED, DANGER_RADIUS, max_turn_rate=W_MAX, thresholds=LEVELS,
                              disturbance=Disturbance(d_max=D_MAX, adversarial=True))
    seeds = disturbance_seeds(2021, STAGE_EVALUATION, "pair", 2, index)
    result = simulate(states, goals, grid, params, run_seeds=seeds, threads=2)
    return int(np.count_nonzero(result.violations.reshape(RUNS, -1).any(axis=1)))


@pytest.mark.slow
def test_the_robust_grid_keeps_two_vehicles_apart_under_the_adversary_at_its_bound():
    options = SolverOptions(n_points=(41, 41, 41))
    robust = solve_value_grid(SPEED, DANGER_RADIUS, max_turn_rate=W_MAX, options=options,
                              disturbance={"turn_rate": D_MAX}, threads=2)
    nominal = solve_value_grid(SPEED, DANGER_RADIUS, max_turn_rate=W_MAX, options=options,
                               threads=2)
    assert _violating_runs(robust) == 0
    assert _violating_runs(nominal) > 0  # the nominal grid's guarantee does not cover it
