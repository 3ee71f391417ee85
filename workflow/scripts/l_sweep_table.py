"""Rule l_sweep_table: the L-sweep table and figure of one setting."""

import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit.evaluation.paper_tables import write_csv_atomic  # noqa: E402
from safeinit.core.io import read_json  # noqa: E402
from safeinit.studies.candidate_sweep import COLUMNS, plot_sweep  # noqa: E402


def main(logger):
    setting = snakemake.wildcards.setting
    table = pd.DataFrame([row for path in snakemake.input.rows for row in read_json(path)["rows"]],
                         columns=list(COLUMNS))
    table = table.sort_values(["n_vehicles", "n_fixed", "L", "strategy"], kind="mergesort")
    write_csv_atomic(table, snakemake.output.table)
    plot_sweep(table, snakemake.output.figure, title=f"{setting}: p_s against the number of candidates")
    logger.info("L sweep of %s: %d rows", setting, len(table))


run_logged(snakemake, "l_sweep_table", main)
