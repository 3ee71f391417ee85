"""Rule score_selectors: every selector on every stored evaluation cell of one setting."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged, simulation_setup  # noqa: E402

from safeinit.evaluation.paper_tables import write_csv_atomic  # noqa: E402
from safeinit.evaluation.selector_tables import REFERENCE_SELECTOR, score_setting  # noqa: E402
from safeinit.selection.registry import SelectorContext, fitted_selector  # noqa: E402


def main(logger):
    w, p = snakemake.wildcards, snakemake.params
    grid, sim, _ = simulation_setup(snakemake)
    selectors = {}
    for n in p.n_vehicles:
        context = SelectorContext(n=n, random_state=0, training={}, selectors=p.selectors,
                                  features=p.features, grid=grid)
        selectors[n] = {name: fitted_selector(name, context,
                                              model_path=snakemake.input.get(f"{name}_N{n}"),
                                              report_path=snakemake.input.get(f"{name}_N{n}_report"))
                        for name in p.selectors["learned"]}
    cell_paths = {(n, f): snakemake.input[f"cell_N{n}_f{f}"] for n in p.n_vehicles
                  for f in range(n)}
    table, timing = score_setting(w.setting, cell_paths, selectors, grid, sim, p.selectors,
                                  p.confidence, progress=logger.info)
    write_csv_atomic(table, snakemake.output.table)
    write_csv_atomic(timing.round(6), snakemake.output.timing)
    pooled = table[table["n_vehicles"] == "all"]
    for _, row in pooled.iterrows():
        logger.info("%s pooled: p_s %.1f%%, mean gap closed %.2f, McNemar p vs %s %s",
                    row["selector"], row["p_s"], row["gap_closed"], REFERENCE_SELECTOR,
                    row.get("mcnemar_p"))


run_logged(snakemake, "score_selectors", main)
