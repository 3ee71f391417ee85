"""The three-vehicle check: does a controller variant keep three vehicles safe? (docs/method.md 3.5)

The paper's controller "guarantees safety for three-vehicle systems". This module tests that
claim on the hard three-vehicle runs of the controller tests: three vehicles on the nominal circle
(radius ``base + per_vehicle * (3 - 3)``), each heading to the centre and flying to its own
antipode (every path crosses every other in the middle), with the origin jitter and one uniform
draw in the neighbourhood box on top. Run ``r`` of a setting draws from the generator keyed
``(seed, STAGE_THREE_VEHICLE, setting, 3, r)``: the runs are the same for every controller
variant, so the variants are compared on paired runs.

The guarantee speaks of runs that start safe. A run is

* *unsafe at the start* when some ordered pair has ``V_ij <= 0`` at t = 0 (no controller can save
  it; about a third of the runs);
* *eligible* when every ordered pair has ``V_ij > start_value_above`` at t = 0 (the threshold
  ``s`` of the guarantee, 1.5 m by default).

Per (setting, variant) the check reports the eligible runs, the eligible runs with a violation,
their total violations, the one-sided Clopper-Pearson upper bound on the violation rate and the
mean goal-arrival time of the successful eligible runs (what the safety costs). Units: m, s.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np
from scipy.stats import beta

from safeinit.reach.dynamics import relative_states
from safeinit.sim.scenarios import ScenarioParams, draw_in_box, nominal_goals, nominal_starts, wrap_angle
from safeinit.core.seeding import STAGE_THREE_VEHICLE, run_generator
from safeinit.core.specs import ThreeVehicleCheckSpec
from safeinit.sim.simulator import SimulationParams, disturbance_run_seeds, simulate

N_VEHICLES = 3

COLUMNS = ("setting", "variant", "thresholds", "prefer_positive_avoider", "dt", "runs",
           "unsafe_start", "eligible", "violating_runs", "violations", "violation_rate",
           "violation_rate_upper", "confidence", "timeouts", "successes",
           "mean_arrival_time_s", "mean_completion_time_s")


def draw_hard_runs(seed: int, setting: str, n_runs: int,
                   params: ScenarioParams) -> tuple[np.ndarray, np.ndarray]:
    """The hard three-vehicle runs ``0..n_runs-1`` of ``setting``, each from its own generator.

    Vehicle ``k`` starts at nominal slot ``k`` and flies to its own antipode; per run, in this
    order: origin jitter ``U(+-origin_jitter_xy)`` in x, y of all three vehicles, then
    ``U(+-origin_jitter_heading)`` in heading, then one draw in the box
    (:func:`safeinit.sim.scenarios.draw_in_box`). Returns ``(states[R, 3, 3], goals[R, 3, 2])``.
    """
    if int(n_runs) != n_runs or n_runs < 1:
        raise ValueError(f"three_vehicle_check.runs must be a positive integer, got {n_runs!r}")
    nominal = nominal_starts(N_VEHICLES, params.base_radius, params.radius_per_vehicle)
    goal_points = nominal_goals(N_VEHICLES, params.base_radius, params.radius_per_vehicle)
    states = np.empty((n_runs, N_VEHICLES, 3))
    for r in range(n_runs):
        rng = run_generator(seed, STAGE_THREE_VEHICLE, setting, N_VEHICLES, r)
        original = nominal.copy()
        original[:, :2] += rng.uniform(-params.origin_jitter_xy, params.origin_jitter_xy,
                                       (N_VEHICLES, 2))
        original[:, 2] = wrap_angle(original[:, 2] + rng.uniform(
            -params.origin_jitter_heading, params.origin_jitter_heading, N_VEHICLES))
        states[r] = draw_in_box(rng, original, params.box_xy, params.box_heading)
    goals = np.broadcast_to(goal_points, (n_runs, N_VEHICLES, 2)).copy()
    return states, goals


def initial_min_value(grid, states: np.ndarray) -> np.ndarray:
    """``min_{i != j} V_ij`` (m) of every run at t = 0 (``+inf`` when every pair is off the grid)."""
    rel = relative_states(states[:, :, None, :], states[:, None, :, :])
    values, _ = grid.lookup(rel)
    n = states.shape[1]
    values[:, np.arange(n), np.arange(n)] = np.inf
    return values.min(axis=(1, 2))


def clopper_pearson_upper(k: int, n: int, confidence: float) -> float:
    """One-sided exact (Clopper-Pearson) upper confidence bound on a rate, ``k`` events in ``n``.

    ``P(Binomial(n, p) <= k) = 1 - confidence`` solved for ``p``: the beta quantile
    ``Beta(k + 1, n - k).ppf(confidence)``; 1 when ``k == n``. With ``k = 0`` it is
    ``1 - (1 - confidence)^(1/n)``, about ``3 / n`` at 95%.
    """
    if n < 1 or not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n and n >= 1, got k={k}, n={n}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if k == n:
        return 1.0
    return float(beta.ppf(confidence, k + 1, n - k))


def check_setting(setting: str, grid, base, check: ThreeVehicleCheckSpec,
                  seed: int, scenario_params: ScenarioParams, threads: int | None = None,
                  progress=None) -> list[dict]:
    """Rows of the three-vehicle table for one setting, one per variant of ``check.variants``.

    ``base`` is the setting's :class:`safeinit.core.specs.SimulationSpec`, which the variants override
    (:meth:`~safeinit.core.specs.SimulationSpec.with_variant`); ``check`` the
    :class:`~safeinit.core.specs.ThreeVehicleCheckSpec`.
    """
    n_runs = int(check.runs)
    states, goals = draw_hard_runs(seed, setting, n_runs, scenario_params)
    min_value = initial_min_value(grid, states)
    unsafe = min_value <= 0.0
    eligible = min_value > float(check.start_value_above)
    n_eligible = int(eligible.sum())
    if n_eligible == 0:
        raise ValueError(f"three_vehicle_check: no run of {setting} starts with every pairwise "
                         f"value above start_value_above = {check.start_value_above}")
    rows = []
    for name in sorted(check.variants):
        variant = check.variants[name]
        params = SimulationParams.from_spec(base.with_variant(variant))
        run_seeds = disturbance_run_seeds(params, seed, STAGE_THREE_VEHICLE, setting, N_VEHICLES,
                                          np.flatnonzero(eligible))
        result = simulate(states[eligible], goals[eligible], grid, params, threads=threads,
                          run_seeds=run_seeds)
        violating = int(np.count_nonzero(result.violations))
        arrival = result.arrival_time[result.success]
        rows.append({
            "setting": setting,
            "variant": name,
            "thresholds": " ".join(f"{s:g}" for s in params.thresholds),
            "prefer_positive_avoider": params.prefer_positive_avoider,
            "dt": params.dt,
            "runs": n_runs,
            "unsafe_start": int(unsafe.sum()),
            "eligible": n_eligible,
            "violating_runs": violating,
            "violations": int(result.violations.sum()),
            "violation_rate": violating / n_eligible,
            "violation_rate_upper": clopper_pearson_upper(violating, n_eligible,
                                                          float(check.confidence)),
            "confidence": float(check.confidence),
            "timeouts": int(result.timeout.sum()),
            "successes": int(result.success.sum()),
            "mean_arrival_time_s": float(arrival.mean()) if arrival.size else float("nan"),
            "mean_completion_time_s": (float(arrival.max(axis=1).mean()) if arrival.size
                                       else float("nan")),
        })
        if progress is not None:
            progress(f"{setting} {name}: {violating} of {n_eligible} eligible runs violate "
                     f"(upper bound {rows[-1]['violation_rate_upper']:.2e})")
    return rows


def passing_variants(table, max_violating_runs: int = 0, min_eligible: int = 1) -> list[str]:
    """Variants with at most ``max_violating_runs`` violating runs in every setting, each with at
    least ``min_eligible`` eligible runs (``table`` a DataFrame of :data:`COLUMNS`)."""
    ok = (table["violating_runs"] <= max_violating_runs) & (table["eligible"] >= min_eligible)
    per_variant = ok.groupby(table["variant"]).all()
    return sorted(per_variant.index[per_variant])


def check_levels(setting: str, grids: Mapping[str, Any], worlds: Mapping[str, Any],
                 check: ThreeVehicleCheckSpec, seed: int, scenario_params: ScenarioParams,
                 threads: int | None = None, progress=None) -> list[dict]:
    """The three-vehicle check of one setting in every world of ``worlds`` (level name: the
    setting's :class:`safeinit.core.specs.SimulationSpec` in that world) on every value grid of
    ``grids`` (name: grid, e.g. ``nominal`` and ``robust``): :func:`check_setting`'s rows with
    the columns ``level`` and ``grid`` first. A run is eligible by the values of the grid it
    flies on."""
    rows = []
    for grid_name, grid in grids.items():
        for level, spec in worlds.items():
            for row in check_setting(setting, grid, spec, check, seed, scenario_params,
                                     threads=threads, progress=progress):
                rows.append({"level": level, "grid": grid_name, **row})
    return rows
