"""Rule l_sweep_cells: success of random, learned and oracle choice against L, every N_fixed of one N."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged, simulation_setup  # noqa: E402

from safeinit.core.io import write_json_atomic  # noqa: E402
from safeinit.core.specs import CandidateSweepSpec  # noqa: E402
from safeinit.evaluation.cells import Cell  # noqa: E402
from safeinit.studies.candidate_sweep import sweep_cell  # noqa: E402
from safeinit.models.kinds import load_model  # noqa: E402


def main(logger):
    w, p = snakemake.wildcards, snakemake.params
    grid, sim, scenario = simulation_setup(snakemake)
    model = load_model(snakemake.input.model)
    sweep = CandidateSweepSpec.from_params(p.sweep)
    rows = []
    for n_fixed in range(int(w.n)):
        logger.info("L sweep %s N=%s N_fixed=%d: %d runs, L in %s", w.setting, w.n, n_fixed,
                    sweep.n_runs, list(sweep.sizes))
        cell = Cell(w.setting, int(w.n), n_fixed, p.seed, scenario, grid, sim,
                    threads=snakemake.threads)
        rows_of_cell = sweep_cell(cell, model, sweep, p.heading_encoding, p.confidence,
                                  reference=p.reference)
        for row in rows_of_cell:
            logger.info("  L=%d %s p_s %.1f%%", row["L"], row["strategy"], row["p_s"])
        rows += rows_of_cell
    write_json_atomic(snakemake.output.rows, {"rows": rows})


run_logged(snakemake, "l_sweep_cell", main)
