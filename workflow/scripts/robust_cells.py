"""Rules robust_cells_N<n>: the evaluation cells of one (setting, N) simulated again in the world
of one disturbance level (safeinit.evaluation.robust_cells), each cell's file written when done."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged, simulation_setup  # noqa: E402

from safeinit.core.specs import GridSpec  # noqa: E402
from safeinit.evaluation.cells import Cell  # noqa: E402
from safeinit.evaluation.robust_cells import (read_nominal_cell, simulate_robust_cell,  # noqa: E402
                                              write_robust_cell)
from safeinit.reach.value_grid import load_value_grid  # noqa: E402


def main(logger):
    w, p = snakemake.wildcards, snakemake.params
    n = int(p.n_vehicles)
    grid, sim, scenario = simulation_setup(snakemake)
    robust_grid = load_value_grid(snakemake.input.robust_grid,
                                  expected=GridSpec.from_params(p.robust_grid))
    for n_fixed, (nominal_path, out_path) in enumerate(zip(snakemake.input.nominal,
                                                          snakemake.output.cells)):
        nominal = read_nominal_cell(nominal_path)
        logger.info("%s %s N=%d N_fixed=%d: %d runs x %d candidates, scoring draw, robust grid "
                    "and %d Monte Carlo draws", w.level, w.setting, n, n_fixed,
                    *nominal["success"].shape, p.mc_draws)
        cell = Cell(w.setting, n, n_fixed, p.seed, scenario, grid, sim, threads=snakemake.threads)
        arrays = simulate_robust_cell(cell, nominal, robust_grid, p.mc_draws,
                                      progress=logger.info)
        write_robust_cell(out_path, arrays)
        logger.info("success: nominal model %.1f%%, scoring draw %.1f%%, robust grid %.1f%%; "
                    "violations per run %.3f (robust grid %.3f)",
                    100 * arrays["nominal_success"].mean(), 100 * arrays["success"].mean(),
                    100 * arrays["robust_success"].mean(), arrays["violations"].mean(),
                    arrays["robust_violations"].mean())


run_logged(snakemake, "robust_cells", main)
