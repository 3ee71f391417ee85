"""Rule train_selector_<name>: fit one learned selector of one (setting, N) and save it with a
report. What the selector is, and what it trains on, comes from its registry entry
(safeinit.selection.registry): the training shards or the scene shards."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit.core.specs import GridSpec  # noqa: E402
from safeinit.datasets.run_shards import labelled_runs, read_dataset, states_and_goals  # noqa: E402
from safeinit.datasets.scene_shards import read_scenes  # noqa: E402
from safeinit.reach.value_grid import load_value_grid  # noqa: E402
from safeinit.selection.registry import SelectorContext, SelectorSpec, kind, selector_seed  # noqa: E402
from safeinit.selection.scene_training import (split_scenes, take_scenes,  # noqa: E402
                                               within_scene_report)
from safeinit.selection.selectors import fit_selector, save_selector  # noqa: E402


def held_out_scenes(w, p, spec, n):
    """``(train, val)`` scenes of this (setting, N): the split every trained selector shares."""
    scenes = read_scenes(snakemake.input.scenes, n)
    train_idx, val_idx = split_scenes(len(scenes["scene_index"]),
                                      spec.training["validation_fraction"], p.seed, w.setting, n)
    return take_scenes(scenes, train_idx), take_scenes(scenes, val_idx)


def main(logger):
    w, p = snakemake.wildcards, snakemake.params
    n, entry = int(w.n), kind(p.selector)
    grid = load_value_grid(snakemake.input.grid, expected=GridSpec.from_params(p.grid))
    spec = SelectorSpec.from_params(p.config)
    selectors = spec.selectors
    seed = selector_seed(p.seed, w.setting, n, p.selector)
    selector = entry.build(SelectorContext(
        n=n, random_state=seed, training=spec.training, selectors=selectors, grid=grid,
        setting=p.setting, conflict_level=p.conflict_level, torch_threads=snakemake.threads))
    augment = list(selectors.get(p.selector, {}).get("augment", []))
    if entry.data == "scenes":  # trained on the scenes, the held-out ones its validation set
        train, val = held_out_scenes(w, p, spec, n)
        # + every run of the training shards
        runs = labelled_runs(snakemake.input.shards, n) if entry.trains_on_runs(selectors) else None
        logger.info("training selector %s for %s N=%d on %d scenes, %d held out%s%s", p.selector,
                    w.setting, n, len(train["scene_index"]), len(val["scene_index"]),
                    "" if runs is None else f", with {len(runs[2])} training runs",
                    f", with their {' and '.join(augment)} images" if augment else "")
        report = entry.fit(selector, train, val, runs=runs, augment=augment)
    else:
        df = read_dataset(snakemake.input.shards, n)
        states, goals = states_and_goals(df, n)
        logger.info("training selector %s for %s N=%d on %d runs", p.selector, w.setting, n,
                    len(df))
        report = fit_selector(selector, states, goals, df["label"].to_numpy(),
                              spec.training["validation_fraction"], seed, augment=augment)
        if snakemake.input.scenes:  # judged on the held-out scenes the scene selectors leave out
            report["within_scene"] = within_scene_report(selector, held_out_scenes(w, p, spec, n)[1])
    report.update(setting=w.setting, n_vehicles=n)
    save_selector(selector, snakemake.output.model, report, snakemake.output.report)
    v = report["validation"]
    logger.info("validation AUC %.3f, accuracy %.3f, Brier %.4f; %d features; trained in %.1f s",
                v["auc"], v["accuracy"], v["brier"], report["n_features"], report["train_time_s"])
    if "within_scene" in report:
        m = report["within_scene"]
        logger.info("held-out scenes: within-scene AUC %.3f, top-1 success %.3f (random %.3f, "
                    "oracle %.3f)", m["within_scene_auc"], m["top1_success"],
                    m["expected_random_success"], m["oracle_success"])


run_logged(snakemake, "train_selector", main)
