"""Rule train_selector: fit one learned selector of one (setting, N) and save it with a report."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit.datasets import read_dataset, states_and_goals  # noqa: E402
from safeinit.interaction import InteractionParams  # noqa: E402
from safeinit.selectors import fit_selector, make_trained_selector, save_selector  # noqa: E402
from safeinit.specs import GridSpec, selector_seed  # noqa: E402
from safeinit.value_grid import load_value_grid  # noqa: E402


def main(logger):
    w, p = snakemake.wildcards, snakemake.params
    n = int(w.n)
    df = read_dataset(snakemake.input.shards, n)
    grid = load_value_grid(snakemake.input.grid, expected=GridSpec.from_params(p.grid))
    selectors = p.config["selectors"]
    interaction = (InteractionParams.from_config(selectors["interaction"], p.setting["speed"],
                                                 p.setting["danger_radius"], p.conflict_level)
                   if "interaction" in selectors else None)
    seed = selector_seed(p.seed, w.setting, n, p.selector)
    selector = make_trained_selector(p.selector, n, p.config["training"], selectors, seed,
                                     interaction_params=interaction, grid=grid)
    states, goals = states_and_goals(df, n)
    logger.info("training selector %s for %s N=%d on %d runs", p.selector, w.setting, n, len(df))
    report = fit_selector(selector, states, goals, df["label"].to_numpy(),
                          p.config["training"]["validation_fraction"], seed,
                          augment=selectors.get(p.selector, {}).get("augment", []))
    report.update(setting=w.setting, n_vehicles=n)
    save_selector(selector, snakemake.output.model, report, snakemake.output.report)
    v = report["validation"]
    logger.info("validation AUC %.3f, accuracy %.3f, Brier %.4f; %d features; trained in %.1f s",
                v["auc"], v["accuracy"], v["brier"], report["n_features"], report["train_time_s"])


run_logged(snakemake, "train_selector", main)
