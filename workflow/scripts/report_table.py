"""Rule report_table: the paper-layout table of one setting, ours beside the paper's, as HTML."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit.evaluation.paper_tables import load_paper_tables  # noqa: E402
from safeinit.report.tables import paper_layout_html, read_layout  # noqa: E402


def main(logger):
    setting = snakemake.wildcards.setting
    paper_layout_html(read_layout(snakemake.input.paper_layout), load_paper_tables(), setting,
                      f"{setting}: success rate p_s and N_col, ours / the paper's",
                      snakemake.output[0])
    logger.info("wrote %s", snakemake.output[0])


run_logged(snakemake, "report_table", main)
