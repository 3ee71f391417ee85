"""Rule tables: the paper-layout, long and comparison tables of one setting."""

import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit.evaluation.paper_tables import comparison_table, load_paper_tables, long_table, paper_layout_table, write_csv_atomic
from safeinit.evaluation.checks import check_cells  # noqa: E402
from safeinit.core.io import read_json  # noqa: E402


def main(logger):
    setting = snakemake.wildcards.setting
    cells = [read_json(path) for path in snakemake.input.metrics]
    check_cells(cells, snakemake.input.metrics)  # ranges and counts; names the file
    long_df = long_table(cells)
    timing = pd.DataFrame([{**{k: c[k] for k in ("setting", "n_vehicles", "n_fixed")},
                            **read_json(t)} for c, t in zip(cells, snakemake.input.timing)])
    write_csv_atomic(paper_layout_table(long_df, setting, snakemake.params.n_vehicles),
                     snakemake.output.paper_layout)
    write_csv_atomic(long_df, snakemake.output.cells)
    write_csv_atomic(comparison_table(long_df, load_paper_tables()), snakemake.output.comparison)
    write_csv_atomic(timing, snakemake.output.timing)
    logger.info("tables of %s: %d cells; online phase %.3f s in total", setting, len(long_df),
                timing["online_time_s"].sum())


run_logged(snakemake, "tables", main)
