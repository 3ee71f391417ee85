"""Rule train_selector: fit one learned selector of one (setting, N) and save it with a report."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit.datasets.run_shards import read_dataset, states_and_goals  # noqa: E402
from safeinit.features.interaction import InteractionParams  # noqa: E402
from safeinit.selection.selectors import fit_selector, make_trained_selector, save_selector  # noqa: E402
from safeinit.selection.selectors import selector_seed  # noqa: E402
from safeinit.core.specs import GridSpec  # noqa: E402
from safeinit.reach.value_grid import load_value_grid  # noqa: E402


def held_out_scenes(w, p, n):
    """``(train, val)`` scenes of this (setting, N): the split every trained selector shares."""
    from safeinit.datasets.scene_shards import read_scenes
    from safeinit.selection.scene_training import split_scenes, take_scenes

    scenes = read_scenes(snakemake.input.scenes, n)
    train_idx, val_idx = split_scenes(len(scenes["scene_index"]),
                                      p.config["training"]["validation_fraction"], p.seed,
                                      w.setting, n)
    return take_scenes(scenes, train_idx), take_scenes(scenes, val_idx)


def main_set_net(logger):
    """set_net: the permutation-invariant network trained with its ranking loss on the scenes."""
    from safeinit.selection.scene_training import fit_set_selector, make_set_selector
    from safeinit.models.set_network import SetFeatureParams

    w, p = snakemake.wildcards, snakemake.params
    n = int(w.n)
    grid = load_value_grid(snakemake.input.grid, expected=GridSpec.from_params(p.grid))
    selectors = p.config["selectors"]
    features = SetFeatureParams.from_config(selectors["interaction"], p.setting["speed"],
                                            p.setting["danger_radius"])
    seed = selector_seed(p.seed, w.setting, n, p.selector)
    selector = make_set_selector(selectors["set_net"], features, grid, seed,
                                 torch_threads=snakemake.threads)
    train, val = held_out_scenes(w, p, n)
    logger.info("training selector set_net for %s N=%d on %d scenes (%s loss), %d held out",
                w.setting, n, len(train["scene_index"]), selectors["set_net"]["loss"],
                len(val["scene_index"]))
    report = fit_set_selector(selector, train, val)
    report.update(setting=w.setting, n_vehicles=n)
    save_selector(selector, snakemake.output.model, report, snakemake.output.report)
    m = report["within_scene"]
    logger.info("held-out scenes: within-scene AUC %.3f, top-1 success %.3f (random %.3f, oracle "
                "%.3f); trained in %.1f s", m["within_scene_auc"], m["top1_success"],
                m["expected_random_success"], m["oracle_success"], report["train_time_s"])


def main(logger):
    w, p = snakemake.wildcards, snakemake.params
    if p.selector == "set_net":
        return main_set_net(logger)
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
    if snakemake.input.scenes:  # judged on the held-out scenes that set_net leaves out
        from safeinit.selection.scene_training import within_scene_report

        report["within_scene"] = within_scene_report(selector, held_out_scenes(w, p, n)[1])
    save_selector(selector, snakemake.output.model, report, snakemake.output.report)
    v = report["validation"]
    logger.info("validation AUC %.3f, accuracy %.3f, Brier %.4f; %d features; trained in %.1f s",
                v["auc"], v["accuracy"], v["brier"], report["n_features"], report["train_time_s"])


run_logged(snakemake, "train_selector", main)
