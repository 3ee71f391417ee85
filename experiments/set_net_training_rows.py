"""What the per-N set_net learns from: its scenes alone, or with the training shards' runs and the
mirror images, for some numbers of epochs; judged on the held-out scenes and on a finished run's
cells.

Every variant is the pipeline's own per-N ``set_net`` (``selection.scene_training``: the network
of ``selectors.set_net``, the seed of ``selector_seed``, each N's scenes split as the pipeline
splits them, ``fit_set_selector``) trained on the scene shards of a finished run
(``<results>/scenes/<setting>/N<n>/``) and, for ``runs``, every run of its training shards
(``<results>/data/<setting>/N<n>/``). It prints, per setting and variant, the held-out scenes'
within-scene AUC (mean over N: what a choice may rest on), the mean share of the expected-random
-> oracle gap closed on the run's evaluation cells (``<results>/evaluation/``; confirmation
only), per N and over the cells, and the training time (s, summed over N).

    python experiments/set_net_training_rows.py --results results --config config.yaml \\
        [--settings v6_r4 v5_r5] [--variants scenes:15 runs+mirror:15 ...]

A variant is ``<data>:<epochs>``, ``<data>`` one of ``scenes``, ``runs``, ``mirror``,
``runs+mirror``. With the config's own rows (``selectors.set_net.training_runs`` and
``augment``) ignored: the variant says what the network learns from.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from safeinit.datasets.run_shards import labelled_runs  # noqa: E402
from safeinit.datasets.scene_shards import read_scenes  # noqa: E402
from safeinit.features.set_features import SetFeatureParams  # noqa: E402
from safeinit.pipeline.config import load_config  # noqa: E402
from safeinit.reach.value_grid import load_value_grid  # noqa: E402
from safeinit.selection.registry import selector_config, selector_seed  # noqa: E402
from safeinit.selection.scene_training import (fit_set_selector, make_set_selector,  # noqa: E402
                                               split_scenes, take_scenes)

# after safeinit, which pins the CPU kernels of numpy and torch before they load
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from any_n_training_data import closure, variant_parser  # noqa: E402


def main() -> None:
    args = variant_parser(__doc__.splitlines()[0], [("scenes", 15), ("runs+mirror", 15)]).parse_args()
    config = load_config(args.config)
    sections = selector_config(config)
    for setting in args.settings:
        values = config["settings"][setting]
        grid = load_value_grid(args.results / "value_grids" / f"{setting}.npz")
        features = SetFeatureParams.from_config(sections["interaction"], values["speed"],
                                                values["danger_radius"])
        for data, epochs in args.variants:
            held_out, cells, train_time = [], {}, 0.0
            for n in config["n_vehicles"]:
                selector = make_set_selector({**sections["set_net"], "epochs": epochs}, features,
                                             grid, selector_seed(config["seed"], setting, n,
                                                                 "set_net"))
                scenes = read_scenes(sorted((args.results / "scenes" / setting / f"N{n}")
                                            .glob("scenes*.npz")), n)
                train_idx, val_idx = split_scenes(len(scenes["scene_index"]),
                                                  config["training"]["validation_fraction"],
                                                  config["seed"], setting, n)
                runs = (labelled_runs(sorted((args.results / "data" / setting / f"N{n}")
                                             .glob("shard*.parquet")), n)
                        if "runs" in data else None)
                report = fit_set_selector(selector, take_scenes(scenes, train_idx),
                                          take_scenes(scenes, val_idx), runs=runs,
                                          augment=["mirror"] if "mirror" in data else ())
                held_out.append(report["within_scene"]["within_scene_auc"])
                train_time += report["train_time_s"]
                cells[n] = [closure(selector, args.results / "evaluation" / setting / f"N{n}" /
                                    f"fixed{f}.npz") for f in range(n)]
            print(json.dumps({
                "setting": setting, "data": data, "epochs": epochs,
                "held_out_auc": round(float(np.mean(held_out)), 4),
                "cells_gap_closed": round(float(np.nanmean([c for v in cells.values() for c in v])), 4),
                "gap_closed_by_n": {n: round(float(np.nanmean(c)), 3) for n, c in cells.items()},
                "train_time_s": round(train_time, 1)}), flush=True)


if __name__ == "__main__":
    main()
