"""Rule evaluate_cell: learned against random choice on one (setting, N, N_fixed) cell."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged, simulation_setup  # noqa: E402

from safeinit.io import write_json_atomic, write_npz_atomic  # noqa: E402
from safeinit.models import load_model  # noqa: E402
from safeinit.online import evaluate_cell  # noqa: E402


def main(logger):
    w, p = snakemake.wildcards, snakemake.params
    n, n_fixed = int(w.n), int(w.fixed)
    grid, sim, scenario = simulation_setup(snakemake)
    model = load_model(snakemake.input.model)
    logger.info("evaluating %s N=%d N_fixed=%d: %d runs x %d candidates", w.setting, n, n_fixed,
                p.evaluation["n_runs"], p.evaluation["n_candidates"])
    metrics, timing, runs = evaluate_cell(w.setting, n, n_fixed, p.seed, model, grid, sim,
                                          scenario, p.evaluation, p.heading_encoding,
                                          threads=snakemake.threads, progress=logger.info,
                                          reference=p.reference)
    write_npz_atomic(snakemake.output.runs, runs)
    write_json_atomic(snakemake.output.timing, timing)
    write_json_atomic(snakemake.output.metrics, metrics)
    logger.info("learned p_s %.1f%% (N_col %.3f), random %.1f%% (N_col %.3f), oracle %.1f%%, "
                "McNemar p %.3g", metrics["learned_p_s"], metrics["learned_N_col"],
                metrics["random_p_s"], metrics["random_N_col"], metrics["oracle_p_s"],
                metrics["mcnemar_p"])


run_logged(snakemake, "evaluate_cell", main)
