"""Rule score_selectors: every selector on every stored evaluation cell of one setting."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged, simulation_setup  # noqa: E402

from safeinit.evaluation.paper_tables import write_csv_atomic  # noqa: E402
from safeinit.models import load_model  # noqa: E402
from safeinit.evaluation.selector_tables import score_setting  # noqa: E402
from safeinit.selection.selectors import FeatureModelSelector, load_selector  # noqa: E402


def main(logger):
    w, p = snakemake.wildcards, snakemake.params
    grid, sim, _ = simulation_setup(snakemake)
    selectors = {}
    for n in p.n_vehicles:
        selectors[n] = {}
        for name in p.selectors["learned"]:
            model_path = snakemake.input[f"{name}_N{n}"]
            if name in p.trained:
                selectors[n][name] = load_selector(name, model_path,
                                                   report_path=snakemake.input[f"{name}_N{n}_report"],
                                                   grid=grid)
            else:  # a model of training.models on the configured feature map
                selectors[n][name] = FeatureModelSelector(name, load_model(model_path),
                                                          p.feature_map)
    cell_paths = {(n, f): snakemake.input[f"cell_N{n}_f{f}"] for n in p.n_vehicles
                  for f in range(n)}
    table, timing = score_setting(w.setting, cell_paths, selectors, grid, sim, p.selectors,
                                  p.confidence, progress=logger.info)
    write_csv_atomic(table, snakemake.output.table)
    write_csv_atomic(timing.round(6), snakemake.output.timing)
    pooled = table[table["n_vehicles"] == "all"]
    for _, row in pooled.iterrows():
        logger.info("%s pooled: p_s %.1f%%, mean gap closed %.2f, McNemar p vs paper_mlp %s",
                    row["selector"], row["p_s"], row["gap_closed"], row.get("mcnemar_p"))


run_logged(snakemake, "score_selectors", main)
