"""Figure rules (fig_*): one script, dispatching on the rule name."""

import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit import figures  # noqa: E402
from safeinit.cell_files import read_cell_runs  # noqa: E402
from safeinit.io import read_json  # noqa: E402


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
        from safeinit.showcase import chosen_start_runs

        runs = read_cell_runs(snakemake.input.runs)
        figures.chosen_starts(runs, chosen_start_runs(runs, snakemake.params.n_runs), out,
                              setting_label(w.setting, snakemake.params.setting))
    elif rule == "fig_snapshots":
        from safeinit.showcase import snapshot_showcase
        from safeinit.specs import GridSpec, SimulationSpec
        from safeinit.value_grid import load_value_grid

        runs = read_cell_runs(snakemake.input.runs)
        grid = load_value_grid(snakemake.input.grid,
                               expected=GridSpec.from_params(snakemake.params.grid))
        sim = SimulationSpec.from_params(snakemake.params.simulation).simulation_params()
        show = snapshot_showcase(runs, grid, sim)
        title = (f"{setting_label(w.setting, snakemake.params.simulation)}, N = {w.n}, "
                 f"N_fixed = 0: run {show.run} (random choice: {show.outcome})")
        figures.snapshots(show.rows, runs["goals"][show.run], sim.danger_radius, sim.dt, out,
                          title, convoy=show.convoy, turn_radius=sim.speed / sim.max_turn_rate)
    elif rule == "fig_roc":
        reports = [read_json(p) for p in snakemake.input.reports]
        figures.roc_curves(reports, out, f"{w.setting} N={w.n}: validation ROC")
    else:
        raise ValueError(f"figures.py does not know rule {rule!r}")
    logger.info("wrote %s", out)


run_logged(snakemake, snakemake.rule, main)
