"""Rules protocol_study_part, protocol_study and fig_protocol_study (docs/method.md,
"Evaluation protocol"): one (setting, reading), the gathered tables, the figure."""

import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged, simulation_setup  # noqa: E402

from safeinit.evaluation.cells import Cell  # noqa: E402
from safeinit.evaluation.paper_tables import load_paper_tables, write_csv_atomic  # noqa: E402
from safeinit.studies.protocol import plot_study, study_cell, study_summary, study_table  # noqa: E402


def part(logger):

    w, p = snakemake.wildcards, snakemake.params
    grid, sim, scenario = simulation_setup(snakemake)
    cells = []
    for n in p.n_vehicles:
        for n_fixed in range(n):
            cell = study_cell(Cell(w.setting, n, n_fixed, p.seed, scenario, grid, sim,
                                   threads=snakemake.threads),
                              w.protocol, n_runs=p.n_runs, n_candidates=p.n_candidates)
            logger.info("%s %s N=%d N_fixed=%d: expected-random p_s %.1f%% (se %.1f), "
                        "oracle %.1f%%", w.protocol, w.setting, n, n_fixed,
                        cell["expected_random_p_s"], cell["expected_random_p_s_se"],
                        cell["oracle_p_s"])
            cells.append(cell)
    write_csv_atomic(pd.DataFrame(cells), snakemake.output.part)


def tables(logger):
    cells = pd.concat([pd.read_csv(path, dtype={"setting": str}) for path in snakemake.input.parts],
                      ignore_index=True)
    table = study_table(cells.to_dict("records"), load_paper_tables())
    summary = study_summary(table)
    write_csv_atomic(table, snakemake.output.table)
    write_csv_atomic(summary, snakemake.output.summary)
    for row in summary.itertuples():
        logger.info("%s %s: %d cells, RMS %.1f, mean %.1f points from the paper", row.protocol,
                    row.setting, row.n_cells, row.rms_diff_p_s, row.mean_diff_p_s)


def figure(logger):
    table = pd.read_csv(snakemake.input.table, dtype={"setting": str})
    plot_study(table, snakemake.output[0], default_protocol=snakemake.params.default_protocol,
               n_vehicles=snakemake.params.n_vehicles)
    logger.info("wrote %s", snakemake.output[0])


BODIES = {"protocol_study_part": part, "protocol_study": tables, "fig_protocol_study": figure}
run_logged(snakemake, snakemake.rule, BODIES[snakemake.rule])
