"""Rule any_n_figure: the share of the gap closed against N, one panel per setting."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit.report.any_n_figure import any_n_closure  # noqa: E402


def main(logger):
    any_n_closure(dict(zip(snakemake.params.settings, snakemake.input.tables)),
                  snakemake.output.figure)
    logger.info("wrote %s", snakemake.output.figure)


run_logged(snakemake, "any_n_figure", main)
