"""What set_net_any learns from: its scenes alone, with the training shards' runs, with the mirror
images, for some numbers of epochs; judged on the held-out scenes and on a finished run's cells.

Every variant is the pipeline's own ``set_net_any`` (``selection.scene_training``: the network of
``selectors.set_net``, the seed of ``any_n_seed``, each N's scenes split as the pipeline splits
them) trained on the scene shards (``<results>/scenes/<setting>/N<n>/``) and, for ``runs``, every
run of the training shards (``<results>/data/<setting>/N<n>/``) of a finished run. It prints, per
variant, the held-out scenes' within-scene AUC and top-1 success (mean over the training N: what
a choice of the variant may rest on) and, for confirmation only, the mean share of the
expected-random -> oracle gap closed on the run's evaluation cells (``--cell-ns``) and on its
zero-shot cells (``<results>/any_n/<setting>/N<n>/``, ``--zero-shot-ns``), per N and over the
cells, with the training time (s).

    python experiments/any_n_training_data.py --results results --config config.yaml \\
        [--settings v6_r4 v5_r5] [--variants scenes:8 runs+mirror:16 ...]

A variant is ``<data>:<epochs>``, ``<data>`` one of ``scenes``, ``runs``, ``mirror``,
``runs+mirror``. With ``--per-n`` each variant is trained once per training N on that N's rows
alone (the same network, seed and split) and judged on that N's cells: what pooling the N adds
beyond the rows themselves.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from safeinit.evaluation.selector_tables import read_cell  # noqa: E402
from safeinit.pipeline.config import load_config  # noqa: E402
from safeinit.reach.value_grid import load_value_grid  # noqa: E402
from safeinit.selection.registry import selector_config  # noqa: E402
from safeinit.selection.scene_training import (any_n_seed, make_any_n_selector,  # noqa: E402
                                               train_any_n_selector)

# after safeinit, which pins the CPU kernels of numpy and torch before they load
import numpy as np  # noqa: E402

DATA = ("scenes", "runs", "mirror", "runs+mirror")


def parse_variant(text: str) -> tuple[str, int]:
    data, _, epochs = text.partition(":")
    if data not in DATA or not epochs.isdigit() or int(epochs) < 1:
        raise argparse.ArgumentTypeError(f"variant {text!r}: <data>:<epochs> with <data> one of "
                                         f"{list(DATA)} and epochs >= 1")
    return data, int(epochs)


def closure(selector, path) -> float:
    """The share of the expected-random -> oracle gap the selector closes on one cell (NaN when
    the oracle is no better than expected random)."""
    cell = read_cell(path)
    scores = selector.score(cell["candidates"], cell["goals"], cell["fixed_mask"])
    success = cell["success"]
    chosen = success[np.arange(len(success)), np.argmax(scores, axis=1)].mean()
    expected, oracle = success.mean(), success.any(axis=1).mean()
    return float((chosen - expected) / (oracle - expected)) if oracle > expected else float("nan")


def variant_parser(description: str, variants) -> argparse.ArgumentParser:
    """The options every training-data experiment shares: ``--results`` (a finished run),
    ``--config``, ``--settings`` and ``--variants`` (``<data>:<epochs>``, default ``variants``)."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--results", default="results", type=Path)
    parser.add_argument("--config", default="config.yaml")
    parser.add_argument("--settings", nargs="+", default=["v6_r4", "v5_r5"])
    parser.add_argument("--variants", nargs="+", type=parse_variant, default=list(variants))
    return parser


def main() -> None:
    parser = variant_parser(__doc__.splitlines()[0], [("scenes", 8), ("runs+mirror", 16)])
    parser.add_argument("--cell-ns", nargs="*", type=int, default=None,
                        help="N of the evaluation cells (default: the config's n_vehicles)")
    parser.add_argument("--zero-shot-ns", nargs="*", type=int, default=None,
                        help="N of the zero-shot cells (default: the config's any_n.zero_shot_n)")
    parser.add_argument("--per-n", action="store_true",
                        help="one network per training N, on its own rows, judged on its cells")
    args = parser.parse_args()
    config = load_config(args.config)
    any_n = config["any_n"]
    if any_n is None:
        parser.error(f"{args.config}: any_n is off")
    cell_ns = config["n_vehicles"] if args.cell_ns is None else args.cell_ns
    zero_shot_ns = any_n["zero_shot_n"] if args.zero_shot_ns is None else args.zero_shot_ns
    sections = selector_config(config)
    for setting in args.settings:
        grid = load_value_grid(args.results / "value_grids" / f"{setting}.npz")
        scene_paths = {n: sorted((args.results / "scenes" / setting / f"N{n}").glob("scenes*.npz"))
                       for n in any_n["train_n"]}
        run_paths = {n: paths for n in any_n["train_n"]
                     if (paths := sorted((args.results / "data" / setting / f"N{n}")
                                         .glob("shard*.parquet")))}
        # (training N, cells' N, zero-shot N) of each network: one for all, or one per N
        fits = ([([n], [n], []) for n in any_n["train_n"] if n in cell_ns] if args.per_n
                else [(list(any_n["train_n"]), list(cell_ns), list(zero_shot_ns))])
        for data, epochs in args.variants:
            held_out, cells, train_time, runs_n = [], {}, 0.0, []
            for train_n, judged_n, unseen_n in fits:
                selector = make_any_n_selector(sections, epochs, config["settings"][setting],
                                               grid, any_n_seed(config["seed"], setting))
                report = train_any_n_selector(
                    {n: scene_paths[n] for n in train_n}, selector,
                    config["training"]["validation_fraction"], config["seed"], setting,
                    run_paths={n: run_paths[n] for n in train_n if n in run_paths}
                    if "runs" in data else None,
                    augment=["mirror"] if "mirror" in data else ())
                held_out += [part["within_scene"] for part in report["per_n"].values()]
                train_time += report["train_time_s"]
                runs_n += report["training_runs_n"]
                for n in judged_n + unseen_n:
                    folder = "any_n" if n in unseen_n else "evaluation"
                    cells[n] = [closure(selector, args.results / folder / setting / f"N{n}" /
                                        f"fixed{f}.npz") for f in range(n)]
            judged = [n for n in cell_ns if n in cells]
            print(json.dumps({
                "setting": setting, "data": data, "epochs": epochs, "per_n": args.per_n,
                "training_runs_n": runs_n,
                "held_out_auc": round(float(np.mean([h["within_scene_auc"] for h in held_out])), 4),
                "held_out_top1": round(float(np.mean([h["top1_success"] for h in held_out])), 4),
                "cells_gap_closed": round(float(np.nanmean(
                    [c for n in judged for c in cells[n]])), 4),
                "zero_shot_gap_closed": (round(float(np.nanmean(
                    [c for n in zero_shot_ns for c in cells[n]])), 4)
                    if zero_shot_ns and not args.per_n else None),
                "gap_closed_by_n": {n: round(float(np.nanmean(c)), 3) for n, c in cells.items()},
                "train_time_s": round(train_time, 1)}), flush=True)


if __name__ == "__main__":
    main()
