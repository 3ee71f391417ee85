"""Rules report_table*: one table of one setting as an HTML page of the report (the paper-layout
table ours beside the paper's, or the cells or selectors table as written)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit.evaluation.paper_tables import load_paper_tables  # noqa: E402
from safeinit.report.tables import paper_layout_html, read_layout, report_table_page  # noqa: E402


def main(logger):
    setting, table = snakemake.wildcards.setting, snakemake.params.table
    if table == "paper_layout":
        paper_layout_html(read_layout(snakemake.input.table), load_paper_tables(), setting,
                          f"{setting}: success rate p_s and N_col per run, ours / the paper's",
                          snakemake.output[0])
    else:
        report_table_page(table, read_layout(snakemake.input.table), setting, snakemake.output[0])
    logger.info("wrote %s", snakemake.output[0])


run_logged(snakemake, snakemake.rule, main)
