"""Rule learning_curve_point: fit one selector on the first M runs and score it on the cells."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit.datasets.run_shards import read_dataset, states_and_goals  # noqa: E402
from safeinit.core.io import write_json_atomic  # noqa: E402
from safeinit.studies.learning_curve import (curve_point,  # noqa: E402
                                     make_curve_selector, prefix_rows)
from safeinit.evaluation.selector_tables import read_cell  # noqa: E402
from safeinit.selection.registry import kind, selector_config, selector_seed  # noqa: E402
from safeinit.reach.value_grid import load_value_grid  # noqa: E402


def curve_scenes(multiple):
    """``(train, held_out)`` scenes of this point's scene shards
    (:func:`safeinit.studies.learning_curve.curve_scene_split`: held out, the default's held-out scenes)."""
    from safeinit.studies.learning_curve import curve_scene_split
    from safeinit.datasets.scene_shards import read_scenes

    w, p = snakemake.wildcards, snakemake.params
    return curve_scene_split(read_scenes(snakemake.input.scenes, int(w.n)), p.scene_base,
                             multiple, p.config["training"]["validation_fraction"], p.seed,
                             w.setting, int(w.n))


def main_scene_selector(logger, grid, cells, seed):
    """A scene-data selector (set_net): trained on the first ``multiple x scenes.runs[N]``
    scenes but the default's held-out ones (its validation set)."""
    from safeinit.studies.learning_curve import scene_curve_point

    w, p = snakemake.wildcards, snakemake.params
    n = int(w.n)
    train, held_out = curve_scenes(int(w.multiple))
    selector = make_curve_selector(w.selector, n, p.config, seed, grid=grid, setting=p.setting)
    logger.info("%s %s N=%d: %d training scenes, %d held out (x%s)", w.selector, w.setting, n,
                len(train["scene_index"]), len(held_out["scene_index"]), w.multiple)
    return scene_curve_point(selector, train, held_out, cells)


def main(logger):
    w, p = snakemake.wildcards, snakemake.params
    n, name = int(w.n), w.selector
    grid = load_value_grid(snakemake.input.grid, expected={
        "speed": p.setting["speed"], "danger_radius": p.setting["danger_radius"]})
    selectors = selector_config(p.config)
    # the seed of train_selector's selectors, so the 1x point is the default's training
    seed = selector_seed(p.seed, w.setting, n, name)
    cells = {f: read_cell(path) for f, path in enumerate(snakemake.input.cells)}
    if kind(name).data == "scenes":
        point = main_scene_selector(logger, grid, cells, seed)
    else:
        df = prefix_rows(read_dataset(snakemake.input.shards, n), p.runs)
        selector = make_curve_selector(name, n, p.config, seed, grid=grid, setting=p.setting)
        states, goals = states_and_goals(df, n)
        section = selectors.get(name)  # selectors.<name>.augment, where it has a section
        augment = section.get("augment", []) if isinstance(section, dict) else []
        logger.info("%s %s N=%d: %d runs (x%s)", name, w.setting, n, len(df), w.multiple)
        point = curve_point(selector, (states, goals, df["label"].to_numpy()), cells,
                            p.config["training"]["validation_fraction"], seed, augment=augment,
                            held_out=curve_scenes(1)[1])
    point.update(setting=w.setting, n_vehicles=n, multiple=int(w.multiple), runs=int(p.runs))
    write_json_atomic(snakemake.output.point, point)
    logger.info("validation AUC %.3f, held-out top-1 success %.3f, mean gap closed %.3f, trained "
                "in %.1f s", point["validation"]["auc"], point["within_scene"]["top1_success"],
                point["mean_gap_closed"], point["train_time_s"])


run_logged(snakemake, "learning_curve_point", main)
