"""Closure of the expected-random -> oracle gap by the set network, beside the stored selectors.

Trains ``set_net`` (and, for comparison, variants of loss and data) per (setting, N) on fresh
scene-grouped data (``safeinit.datasets.scene_shards``, drawn with the config's seed and protocol), picks
nothing from the evaluation cells (hyper-parameters come from ``--variants``; compare them with
``--validate-only``, which reports the held-out *training* scenes only), then scores every stored
evaluation cell of a finished run (``<results>/evaluation/<setting>/N<n>/fixed<f>.npz``) with
the new selectors and with the stored ``paper_mlp`` and ``interaction_gbm``
(``<results>/selectors/``), and prints the mean share of the gap closed per setting and over all
cells, the within-scene metrics of the held-out scenes and the online time per cell (ms,
``safeinit.selection.selectors.timed_choice``).

    python experiments/set_network_closure.py --results /work/main/results --out /tmp/bench \\
        [--scenes 3000] [--variants listwise pairwise pointwise] [--settings v6_r4 v5_r5] [--ns 4 5 6]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from safeinit.pipeline.config import load_config  # noqa: E402
from safeinit.sim.scenarios import ScenarioParams  # noqa: E402
from safeinit.datasets.run_shards import ShardTask  # noqa: E402
from safeinit.datasets.scene_shards import (generate_scene_shard, read_scene_shard, scene_rows,  # noqa: E402
                                 write_scene_shard)
from safeinit.selection.scene_training import (fit_set_selector, make_set_selector, split_scenes,  # noqa: E402
                                     take_scenes, within_scene_report)
from safeinit.evaluation.selector_tables import cell_choices, read_cell, selector_rows  # noqa: E402
from safeinit.selection.registry import DEFAULTS, selector_config  # noqa: E402
from safeinit.selection.selectors import FeatureModelSelector, load_selector, timed_choice  # noqa: E402
from safeinit.features.set_features import SetFeatureParams  # noqa: E402
from safeinit.sim.simulator import SimulationParams  # noqa: E402
from safeinit.reach.value_grid import load_value_grid  # noqa: E402

# after safeinit, which pins the CPU kernels of numpy and torch before they load
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

VARIANTS = {  # name -> overrides of selectors.set_net
    "listwise": {"loss": "listwise"},
    "pairwise": {"loss": "pairwise"},
    "pointwise": {"loss": "pointwise", "bce_weight": 1.0},
    "listwise_h64": {"loss": "listwise", "hidden_units": 64},
    "listwise_nobce": {"loss": "listwise", "bce_weight": 0.0},
    "pointwise_h16": {"loss": "pointwise", "bce_weight": 1.0, "hidden_units": 16},
    "pointwise_h24": {"loss": "pointwise", "bce_weight": 1.0, "hidden_units": 24},
    "pointwise_e1": {"loss": "pointwise", "bce_weight": 1.0, "edge_layers": 1},
    "pointwise_e1_h16": {"loss": "pointwise", "bce_weight": 1.0, "edge_layers": 1,
                         "hidden_units": 16},
    "pointwise_eu16": {"loss": "pointwise", "bce_weight": 1.0, "edge_units": 16},
    "pointwise_e1_eu16": {"loss": "pointwise", "bce_weight": 1.0, "edge_layers": 1,
                          "edge_units": 16},
    "pointwise_h24_eu16": {"loss": "pointwise", "bce_weight": 1.0, "hidden_units": 24,
                           "edge_units": 16},
}


def scenes_for(out, config, setting, n, count, grid, sim, scenario, scenes_from=None):
    if scenes_from is not None:  # the scene shards of a finished run (its set_net's own data)
        from safeinit.datasets.scene_shards import read_scenes

        return read_scenes(sorted((Path(scenes_from) / "scenes" / setting / f"N{n}")
                                  .glob("scenes*.npz")), n)
    path = out / f"scenes_{setting}_N{n}_{count}.npz"
    if path.exists():
        return read_scene_shard(path)[0]
    task = ShardTask(setting, n, 0, count, config["seed"], scenario, sim, grid, threads=1)
    arrays = generate_scene_shard(task, config["evaluation"]["n_candidates"])
    write_scene_shard(path, arrays, {"setting": setting, "n_vehicles": n, "start": 0,
                                     "stop": count, "seed": config["seed"]})
    return arrays


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", default="results")
    parser.add_argument("--config", default="config.yaml")
    parser.add_argument("--out", required=True)
    parser.add_argument("--scenes", type=int, default=3000)
    parser.add_argument("--epochs", type=int, default=None)
    parser.add_argument("--variants", nargs="*", default=["pointwise"])
    parser.add_argument("--gbm-scenes", action="store_true",
                        help="also interaction_gbm trained pointwise on the scene rows")
    parser.add_argument("--settings", nargs="+", default=["v6_r4", "v5_r5"])
    parser.add_argument("--ns", nargs="+", type=int, default=[4, 5, 6])
    parser.add_argument("--validate-only", action="store_true")
    parser.add_argument("--scenes-from", default=None,
                        help="a finished run's results folder: train on its scene shards "
                             "(the data of its set_net) instead of drawing --scenes new ones")
    parser.add_argument("--random-state", type=int, default=12345)
    args = parser.parse_args()
    config = load_config(args.config)
    sel = selector_config(config)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    base = Path(args.results)
    scenario = ScenarioParams.from_config(config)
    rows, report = [], []
    for setting in args.settings:
        s = config["settings"][setting]
        grid = load_value_grid(base / "value_grids" / f"{setting}.npz")
        sim = SimulationParams.from_config(config, setting)
        fparams = SetFeatureParams.from_config(sel["interaction"], s["speed"], s["danger_radius"])
        for n in args.ns:
            started = time.perf_counter()
            scenes = scenes_for(out, config, setting, n, args.scenes, grid, sim, scenario,
                                args.scenes_from)
            sim_s = time.perf_counter() - started
            tr, va = split_scenes(len(scenes["scene_index"]),
                                  config["training"]["validation_fraction"], config["seed"],
                                  setting, n)
            train, val = take_scenes(scenes, tr), take_scenes(scenes, va)
            selectors = {}
            for name in ("paper_mlp", "interaction_gbm"):
                d = base / "selectors" / setting / f"N{n}"
                suffix = ".pt" if name == "paper_mlp" else ".skops"
                selectors[name] = load_selector(name, d / f"{name}{suffix}",
                                                report_path=d / f"{name}.json", grid=grid)
            for variant in args.variants:
                section = {**DEFAULTS["set_net"], **sel.get("set_net", {}), **VARIANTS[variant]}
                if args.epochs:
                    section["epochs"] = args.epochs
                selector = make_set_selector(section, fparams, grid, random_state=args.random_state)
                rep = fit_set_selector(selector, train, val)
                name = f"set_net_{variant}"
                selectors[name] = selector
                print(f"{setting} N={n} {name}: trained in {rep['train_time_s']:.1f} s "
                      f"(scenes simulated in {sim_s:.1f} s); held-out scenes: "
                      f"AUC {rep['within_scene']['within_scene_auc']:.3f}, "
                      f"top-1 {rep['within_scene']['top1_success']:.3f} "
                      f"(gap {rep['within_scene']['top1_gap_closed']:.3f})", flush=True)
            if args.gbm_scenes:
                from safeinit.selection.registry import SelectorContext, build_selector

                g = build_selector("interaction_gbm", SelectorContext(
                    n=n, random_state=12345, training=config["training"], selectors=sel,
                    grid=grid, setting=s, conflict_level=max(config["safety"]["threshold"])))
                st, go, y, _ = scene_rows(train)
                g.model.fit(g.features(st, go), y)
                selectors["interaction_gbm_scenes"] = g
            for name, selector in selectors.items():
                m = within_scene_report(selector, val)
                report.append({"setting": setting, "n_vehicles": n, "selector": name, **m})
                print(f"  {name}: held-out within-scene AUC {m['within_scene_auc']:.3f}, "
                      f"top-1 {m['top1_success']:.3f}, gap {m['top1_gap_closed']:.3f}", flush=True)
            if args.validate_only:
                continue
            for f in range(n):
                cell = read_cell(base / "evaluation" / setting / f"N{n}" / f"fixed{f}.npz")
                scores, seconds = {}, {}
                for name, selector in selectors.items():
                    _, scores[name], seconds[name] = timed_choice(
                        selector, cell["candidates"], cell["goals"], cell["fixed_mask"])
                choices = cell_choices(cell, scores, None, [])
                for r in selector_rows(setting, n, f, cell, choices, 0.95):
                    r["online_ms"] = 1000.0 * seconds.get(r["selector"], 0.0)
                    rows.append(r)
    pd.DataFrame(report).to_csv(out / "within_scene.csv", index=False)
    if not rows:
        return
    df = pd.DataFrame(rows)
    df.to_csv(out / "cells.csv", index=False)
    summary = df.groupby(["selector", "setting"])["gap_closed"].mean().unstack()
    summary["all cells"] = df.groupby("selector")["gap_closed"].mean()
    summary["online ms per cell"] = df.groupby("selector")["online_ms"].mean()
    print(summary.round(3).to_string())
    (out / "summary.json").write_text(json.dumps(summary.round(4).to_dict(), indent=1))


if __name__ == "__main__":
    main()
