"""Rule any_n_table: set_net_any, the per-N selectors, random and the oracle on every evaluation
and zero-shot cell of one setting (safeinit.evaluation.any_n)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit.evaluation.any_n import load_any_n_selector, score_any_n  # noqa: E402
from safeinit.evaluation.paper_tables import write_csv_atomic  # noqa: E402
from safeinit.reach.value_grid import load_value_grid  # noqa: E402
from safeinit.selection.registry import SelectorContext, fitted_selector  # noqa: E402


def main(logger):
    w, p, files = snakemake.wildcards, snakemake.params, snakemake.input
    grid = load_value_grid(files.grid)
    any_selector = load_any_n_selector(files.model, files.report, grid, w.setting)
    per_n = {}
    for n in p.n_vehicles:
        context = SelectorContext(n=n, random_state=0, training={}, selectors=p.selectors,
                                  features=p.features, grid=grid)
        per_n[n] = {name: fitted_selector(name, context, model_path=files.get(f"{name}_N{n}"),
                                          report_path=files.get(f"{name}_N{n}_report"))
                    for name in p.any_n["compare"]}
    cell_paths = {(n, f): files[f"cell_N{n}_f{f}"] for n in p.n_vehicles for f in range(n)}
    zero_shot = {(n, f): files[f"cell_N{n}_f{f}"] for n in p.any_n["zero_shot_n"] for f in range(n)}
    table, timing = score_any_n(w.setting, cell_paths, zero_shot, any_selector, per_n,
                                p.any_n["train_n"], p.confidence, progress=logger.info)
    write_csv_atomic(table, snakemake.output.table)
    write_csv_atomic(timing.round(6), snakemake.output.timing)
    pooled = table[table["n_fixed"].astype(str) == "all"]
    for _, row in pooled.iterrows():
        logger.info("%s N=%s: p_s %.1f%%, mean gap closed %.2f", row["selector"],
                    row["n_vehicles"], row["p_s"], row["gap_closed"])


run_logged(snakemake, "any_n_table", main)
