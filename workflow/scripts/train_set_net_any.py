"""Rule train_set_net_any: one set network per setting for any N (safeinit.evaluation.any_n),
trained on the scene shards of every N of any_n.train_n, saved with its report."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit.core.specs import GridSpec  # noqa: E402
from safeinit.reach.value_grid import load_value_grid  # noqa: E402
from safeinit.selection.scene_training import (any_n_seed, make_any_n_selector,  # noqa: E402
                                               train_any_n_selector)
from safeinit.selection.selectors import save_selector  # noqa: E402


def main(logger):
    w, p = snakemake.wildcards, snakemake.params
    grid = load_value_grid(snakemake.input.grid, expected=GridSpec.from_params(p.grid))
    selector = make_any_n_selector(p.selectors, p.any_n["epochs"], p.setting, grid,
                                   any_n_seed(p.seed, w.setting), torch_threads=snakemake.threads)
    scene_paths = {int(n): list(snakemake.input[f"scenes_N{n}"]) for n in p.any_n["train_n"]}
    run_paths = {int(k[len("runs_N"):]): list(v) for k, v in snakemake.input.items()
                 if k.startswith("runs_N")}
    logger.info("training set_net_any for %s on the scenes of N = %s, the training runs of "
                "N = %s, augmented by %s", w.setting, sorted(scene_paths), sorted(run_paths),
                p.any_n["augment"] or "nothing")
    report = train_any_n_selector(scene_paths, selector, p.validation_fraction, p.seed, w.setting,
                                  run_paths=run_paths, augment=p.any_n["augment"],
                                  progress=logger.info)
    save_selector(selector, snakemake.output.model, report, snakemake.output.report)
    for n, part in report["per_n"].items():
        m = part["within_scene"]
        logger.info("N=%s held out: within-scene AUC %.3f, top-1 success %.3f", n,
                    m["within_scene_auc"], m["top1_success"])
    logger.info("trained in %.1f s", report["train_time_s"])


run_logged(snakemake, "train_set_net_any", main)
