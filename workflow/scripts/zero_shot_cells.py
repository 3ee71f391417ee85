"""Rules zero_shot_cells_N<n>: every N_fixed cell of an N no selector is trained on, drawn as the
evaluation would draw it, every candidate simulated (safeinit.evaluation.any_n)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged, simulation_setup  # noqa: E402

from safeinit.core.specs import EvaluationSpec  # noqa: E402
from safeinit.evaluation.any_n import simulate_zero_shot_cell, write_zero_shot_cell  # noqa: E402
from safeinit.evaluation.cells import Cell  # noqa: E402


def main(logger):
    setting, p = snakemake.wildcards.setting, snakemake.params
    n = int(p.n_vehicles)
    ev = EvaluationSpec.from_params(p.evaluation)
    grid, sim, scenario = simulation_setup(snakemake)
    for n_fixed in range(n):
        cell = Cell(setting, n, n_fixed, ev.seed, scenario, grid, sim, threads=snakemake.threads)
        arrays = simulate_zero_shot_cell(cell, ev.n_runs, ev.n_candidates)
        write_zero_shot_cell(snakemake.output.runs[n_fixed], arrays)
        logger.info("zero-shot %s N=%d N_fixed=%d: %d runs x %d candidates, candidate success "
                    "%.1f%%", setting, n, n_fixed, ev.n_runs, ev.n_candidates,
                    100.0 * arrays["success"].mean())


run_logged(snakemake, "zero_shot_cells", main)
