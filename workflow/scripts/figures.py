"""Figure rules: fig_value_grid and fig_success (one per setting) and figures_n (the chosen
starts, the two snapshots and the ROC figures of one (setting, N), one job: each alone is mostly
start-up)."""

import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit.report import figures  # noqa: E402
from safeinit.evaluation.cell_files import read_cell_runs  # noqa: E402
from safeinit.core.io import read_json  # noqa: E402


def setting_label(setting, params):
    return f"{setting} (v = {params['speed']:g} m/s, R_c = {params['danger_radius']:g} m)"


def snapshot_title(w, p, show, n_fixed):
    return (f"{setting_label(w.setting, p.simulation)}, N = {w.n}, N_fixed = {n_fixed}: "
            f"run {show.run} (random choice: {show.outcome})")


def vehicle_figures(w, p, out):
    """The chosen starts and the snapshots (N_fixed = 0 and one N_fixed > 0) of one (setting, N),
    all on one arena."""
    from safeinit.report.showcase import chosen_start_runs, snapshot_showcase
    from safeinit.sim.simulator import SimulationParams
    from safeinit.core.specs import GridSpec, SimulationSpec
    from safeinit.reach.value_grid import load_value_grid

    grid = load_value_grid(snakemake.input.grid, expected=GridSpec.from_params(p.grid))
    sim = SimulationParams.from_spec(SimulationSpec.from_params(p.simulation))
    runs = read_cell_runs(snakemake.input.runs)
    fixed_runs = read_cell_runs(snakemake.input.runs_fixed)
    show = snapshot_showcase(runs, grid, sim)
    show_fixed = snapshot_showcase(fixed_runs, grid, sim, convoy=False)
    arena = figures.setting_arena(
        [runs["candidates"], runs["goals"], *show.point_sets(), *show_fixed.point_sets()],
        sim.danger_radius)
    figures.chosen_starts(runs, chosen_start_runs(runs, p.n_runs), out.chosen_starts,
                          setting_label(w.setting, p.simulation), arena=arena)
    figures.snapshots(show.rows, sim, out.snapshots, snapshot_title(w, p, show, 0),
                      convoy=show.convoy, arena=arena)
    figures.snapshots(show_fixed.rows, sim, out.snapshots_fixed,
                      snapshot_title(w, p, show_fixed, p.n_fixed), arena=arena)


def main(logger):
    rule, w, p = snakemake.rule, snakemake.wildcards, snakemake.params
    if rule == "fig_value_grid":
        from safeinit.reach.value_grid import load_value_grid

        figures.value_grid_slices(load_value_grid(snakemake.input.grid), snakemake.output[0],
                                  p.threshold)
    elif rule == "fig_success":
        cells = pd.read_csv(snakemake.input.cells)
        figures.success_by_cell(cells, snakemake.output[0], f"{w.setting}: success rate per cell")
    elif rule == "figures_n":
        out = snakemake.output
        vehicle_figures(w, p, out)
        reports = [read_json(path) for path in snakemake.input.reports]
        selector_reports = [read_json(path) for path in snakemake.input.selector_reports]
        figures.roc_curves(reports, out.roc, f"{w.setting} N={w.n}: validation ROC",
                           selector_reports)
    elif rule == "fig_selector_closure":
        tables = {s: pd.read_csv(t, dtype={"n_vehicles": str, "n_fixed": str})
                  for s, t in zip(p.settings, snakemake.input.tables)}
        figures.selector_closure(tables, snakemake.output[0])
    else:
        raise ValueError(f"figures.py does not know rule {rule!r}")
    for path in snakemake.output:
        logger.info("wrote %s", path)


run_logged(snakemake, snakemake.rule, main)
