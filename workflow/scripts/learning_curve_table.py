"""Rule learning_curve_table: the curve points of one setting as a table and a figure."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit.evaluation.paper_tables import write_csv_atomic  # noqa: E402
from safeinit.core.io import read_json  # noqa: E402
from safeinit.studies.learning_curve import curve_table, plot_curves  # noqa: E402


def main(logger):
    table = curve_table([read_json(path) for path in snakemake.input.points])
    write_csv_atomic(table, snakemake.output.table)
    plot_curves(table, snakemake.output.figure, title=f"learning curves, {snakemake.wildcards.setting}")
    logger.info("%d points", len(table))


run_logged(snakemake, "learning_curve_table", main)
