"""Rule learning_curve_point: fit one selector on the first M runs and score it on the cells."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit.datasets import read_dataset, states_and_goals  # noqa: E402
from safeinit.interaction import InteractionParams  # noqa: E402
from safeinit.io import write_json_atomic  # noqa: E402
from safeinit.learning_curve import curve_point, make_curve_selector, prefix_rows  # noqa: E402
from safeinit.seeding import STAGE_TRAINING, integer_seed  # noqa: E402
from safeinit.selector_tables import read_cell  # noqa: E402
from safeinit.selectors import LEARNED_SELECTORS, selector_config  # noqa: E402
from safeinit.value_grid import load_value_grid  # noqa: E402


def main(logger):
    w, p = snakemake.wildcards, snakemake.params
    n, name = int(w.n), w.selector
    df = prefix_rows(read_dataset(snakemake.input.shards, n), p.runs)
    grid = load_value_grid(snakemake.input.grid, expected={
        "speed": p.setting["speed"], "danger_radius": p.setting["danger_radius"]})
    selectors = selector_config(p.config)
    interaction = InteractionParams.from_config(selectors["interaction"], p.setting["speed"],
                                                p.setting["danger_radius"],
                                                max(p.config["safety"]["threshold"]))
    # the seed of train_selector's selectors, so the 1x point is the default's training
    key = 100 + (LEARNED_SELECTORS.index(name) if name in LEARNED_SELECTORS else 50)
    seed = integer_seed(p.seed, STAGE_TRAINING, w.setting, n, key)
    selector = make_curve_selector(name, n, p.config, seed, interaction_params=interaction,
                                   grid=grid)
    cells = {f: read_cell(path) for f, path in enumerate(snakemake.input.cells)}
    states, goals = states_and_goals(df, n)
    section = selectors.get(name)  # selectors.<name>.augment, where the selector has a section
    augment = section.get("augment", []) if isinstance(section, dict) else []
    logger.info("%s %s N=%d: %d runs (x%s)", name, w.setting, n, len(df), w.multiple)
    point = curve_point(selector, states, goals, df["label"].to_numpy(), cells,
                        p.config["training"]["validation_fraction"], seed, augment=augment)
    point.update(setting=w.setting, n_vehicles=n, multiple=int(w.multiple), runs=int(p.runs))
    write_json_atomic(snakemake.output.point, point)
    logger.info("validation AUC %.3f, mean gap closed %.3f, trained in %.1f s",
                point["validation"]["auc"], point["mean_gap_closed"], point["train_time_s"])


run_logged(snakemake, "learning_curve_point", main)
