"""Rules evaluate_cells_N<n>: learned against random choice on every N_fixed cell of one
(setting, N), each cell's files written as soon as it is done (safeinit.evaluation.cell_files)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged, simulation_setup  # noqa: E402

from safeinit.evaluation.cell_files import write_cell  # noqa: E402
from safeinit.models.kinds import load_model  # noqa: E402
from safeinit.evaluation.cells import Cell, evaluate_cell  # noqa: E402
from safeinit.core.specs import EvaluationSpec  # noqa: E402


def main(logger):
    setting, p, out = snakemake.wildcards.setting, snakemake.params, snakemake.output
    n = int(p.n_vehicles)
    ev = EvaluationSpec.from_params(p.evaluation)
    grid, sim, scenario = simulation_setup(snakemake)
    model = load_model(snakemake.input.model)
    for n_fixed in range(n):
        logger.info("evaluating %s N=%d N_fixed=%d: %d runs x %d candidates", setting, n, n_fixed,
                    ev.n_runs, ev.n_candidates)
        cell = Cell(setting, n, n_fixed, ev.seed, scenario, grid, sim, threads=snakemake.threads)
        metrics, timing, runs = evaluate_cell(cell, model, ev.evaluation_config(),
                                              ev.heading_encoding, progress=logger.info,
                                              reference=ev.reference)
        write_cell({"metrics": out.metrics[n_fixed], "timing": out.timing[n_fixed],
                    "runs": out.runs[n_fixed]}, metrics, timing, runs)
        logger.info("learned p_s %.1f%% (N_col %.3f), random %.1f%% (N_col %.3f), oracle %.1f%%, "
                    "McNemar p %.3g", metrics["learned_p_s"], metrics["learned_N_col"],
                    metrics["random_p_s"], metrics["random_N_col"], metrics["oracle_p_s"],
                    metrics["mcnemar_p"])


run_logged(snakemake, "evaluate_cells", main)
