"""Rule robust_tables: the robust selector, timing and grid tables and the figure of p_s against
the disturbance level, from every (level, setting) score file."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit.report.robust_outputs import write_robust_tables  # noqa: E402


def main(logger):
    p, out = snakemake.params, snakemake.output
    table = write_robust_tables(snakemake.input.scores, p.levels, p.confidence,
                                {"table": out.table, "timing": out.timing, "grid": out.grid,
                                 "figure": out.figure})
    pooled = table[table["n_vehicles"] == "all"]
    for _, row in pooled.iterrows():
        logger.info("%s %s %s pooled: p_s %.1f%%, gap closed %.2f, McNemar p vs nominal_rollout "
                    "%s", row["level"], row["setting"], row["selector"], row["p_s"],
                    row["gap_closed"], row.get("mcnemar_p"))


run_logged(snakemake, "robust_tables", main)
