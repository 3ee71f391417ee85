"""Figure rules (fig_*): one script, dispatching on the rule name."""

import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit import figures  # noqa: E402
from safeinit.io import read_json, read_npz  # noqa: E402


def load_runs(path):
    return read_npz(path)  # checksum verified; errors name the file and the remedy


def setting_label(setting, params):
    return f"{setting} (v = {params['speed']:g} m/s, R_c = {params['danger_radius']:g} m)"


def main(logger):
    rule, w, out = snakemake.rule, snakemake.wildcards, snakemake.output[0]
    if rule == "fig_value_grid":
        from safeinit.value_grid import load_value_grid

        figures.value_grid_slices(load_value_grid(snakemake.input.grid), out,
                                  snakemake.params.threshold)
    elif rule == "fig_success":
        cells = pd.read_csv(snakemake.input.cells)
        figures.success_by_cell(cells, out, f"{w.setting}: success rate per cell")
    elif rule == "fig_chosen_starts":
        runs = load_runs(snakemake.input.runs)
        figures.chosen_starts(runs, figures.showcase_runs(runs, snakemake.params.n_runs), out,
                              setting_label(w.setting, snakemake.params.setting))
    elif rule == "fig_snapshots":
        from safeinit.datasets import simulation_config
        from safeinit.simulator import SimulationParams, simulate
        from safeinit.value_grid import load_value_grid

        runs = load_runs(snakemake.input.runs)
        grid = load_value_grid(snakemake.input.grid)
        sim = SimulationParams.from_config(simulation_config(snakemake.params.simulation, w.setting),
                                           w.setting)
        r = figures.showcase_runs(runs, 1, random_failure="violation")[0]

        def replay(run, choice):
            start = runs["candidates"][run, choice][None]
            return simulate(start, runs["goals"][run][None], grid, sim, record=True)

        rows = [(f"{name} choice", replay(r, runs[f"{name}_choice"][r]))
                for name in ("learned", "random")]
        timeouts = figures.timeout_runs(runs, "random")
        convoy = None
        if timeouts:
            t = timeouts[0]
            convoy = (f"run {t}, random choice", replay(t, runs["random_choice"][t]),
                      runs["goals"][t])
        outcome = figures.outcome_text(runs["success"][r, runs["random_choice"][r]],
                                       runs["violations"][r, runs["random_choice"][r]])
        title = (f"{setting_label(w.setting, snakemake.params.simulation)}, N = {w.n}, "
                 f"N_fixed = 0: run {r} (random choice: {outcome})")
        figures.snapshots(rows, runs["goals"][r], sim.danger_radius, sim.dt, out, title,
                          convoy=convoy, turn_radius=sim.speed / sim.max_turn_rate)
    elif rule == "fig_roc":
        reports = [read_json(p) for p in snakemake.input.reports]
        figures.roc_curves(reports, out, f"{w.setting} N={w.n}: validation ROC")
    elif rule == "fig_selector_closure":
        tables = {s: pd.read_csv(t, dtype={"n_vehicles": str, "n_fixed": str})
                  for s, t in zip(snakemake.params.settings, snakemake.input.tables)}
        figures.selector_closure(tables, out)
    else:
        raise ValueError(f"figures.py does not know rule {rule!r}")
    logger.info("wrote %s", out)


run_logged(snakemake, snakemake.rule, main)
