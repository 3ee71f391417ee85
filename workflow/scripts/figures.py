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


def showcase_runs(runs, count):
    """Runs where learned succeeded and random failed first, then any others."""
    r = np.arange(len(runs["learned_choice"]))
    ok_l = runs["success"][r, runs["learned_choice"]]
    ok_r = runs["success"][r, runs["random_choice"]]
    order = np.concatenate([r[ok_l & ~ok_r], r[~(ok_l & ~ok_r)]])
    return [int(i) for i in order[:count]]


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
        figures.chosen_starts(runs, showcase_runs(runs, snakemake.params.n_runs), out)
    elif rule == "fig_snapshots":
        from safeinit.datasets import simulation_config
        from safeinit.simulator import SimulationParams, simulate
        from safeinit.value_grid import load_value_grid

        runs = load_runs(snakemake.input.runs)
        grid = load_value_grid(snakemake.input.grid)
        sim = SimulationParams.from_config(simulation_config(snakemake.params.simulation, w.setting),
                                           w.setting)
        r = showcase_runs(runs, 1)[0]
        rows = []
        for label, choice in (("learned", runs["learned_choice"][r]), ("random", runs["random_choice"][r])):
            start = runs["candidates"][r, choice][None]
            rows.append((label, simulate(start, runs["goals"][r][None], grid, sim, record=True)))
        figures.snapshots(rows, sim.danger_radius, sim.dt, out, f"{w.setting} N={w.n}, run {r}")
    elif rule == "fig_roc":
        reports = [read_json(p) for p in snakemake.input.reports]
        figures.roc_curves(reports, out, f"{w.setting} N={w.n}: validation ROC")
    else:
        raise ValueError(f"figures.py does not know rule {rule!r}")
    logger.info("wrote %s", out)


run_logged(snakemake, snakemake.rule, main)
