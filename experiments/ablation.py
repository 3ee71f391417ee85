"""Ablation of the learned selectors: which feature groups, which augmentation, on the default data.

Trains on the default experiment's training shards (``<results>/data/<setting>/N<n>/*.parquet``,
read only) and scores on its stored evaluation cells (``<results>/evaluation/<setting>/N<n>/
fixed<f>.npz``): per variant, the validation AUC and the mean share of the expected-random ->
oracle gap closed over the N cells (``safeinit.studies.learning_curve.curve_point``), per (setting, N)
and pooled (mean over all cells of the settings and N run). Variants:

- ``interaction_gbm`` (the registry's estimator, ``selectors.interaction_gbm``) on subsets of
  the interaction feature groups (``safeinit.features.interaction``): ``V`` (pair min/max value, each
  vehicle's lowest value as first and as second car, the conflict-pair count), ``approach``
  (closest-approach distance and time on the goal and heading paths), ``meets`` (meeting counts
  per vehicle and in total), ``geometry`` (distance to goal, bearing error), and ``plain`` (the
  seam-free per-vehicle map of ``features``: ordered states and goals);
- ``mlp`` (``training.mlp``'s network) on the plain map, with and without symmetry augmentation,
  and on the interaction features;
- ``paper_mlp`` with and without augmentation.

Each variant is one fit per (setting, N) on ``data.runs[N]`` runs; ``--multiple k`` uses the
first ``k x data.runs[N]`` runs when the shards hold them.

    python experiments/ablation.py [--results /work/main/results] [--settings v6_r4 v5_r5]
        [--sizes 5] [--variants all noV ...] [--out results/learning_curve/tables/ablation.csv]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from safeinit.pipeline.config import run_config, validate_config  # noqa: E402
from safeinit.datasets.run_shards import read_dataset, states_and_goals  # noqa: E402
from safeinit.evaluation.paper_tables import write_csv_atomic  # noqa: E402
from safeinit.features.paper_map import feature_vector  # noqa: E402
from safeinit.features.interaction import (InteractionParams, interaction_feature_names,  # noqa: E402
                                  interaction_features)
from safeinit.studies.learning_curve import curve_point, make_curve_selector, prefix_rows  # noqa: E402
from safeinit.evaluation.selector_tables import read_cell  # noqa: E402
from safeinit.selection.registry import selector_config, selector_seed  # noqa: E402
from safeinit.reach.value_grid import load_value_grid  # noqa: E402

# after safeinit, which pins the CPU kernels of numpy and torch before they load
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
GROUP_COLUMNS = {
    "V": ("min_value", "max_value", "min_value_first", "min_value_second", "conflict_pairs"),
    "approach": ("goal_distance", "goal_time", "heading_distance", "heading_time"),
    "meets": ("goal_meets", "heading_meets", "goal_meeting_pairs", "heading_meeting_pairs"),
    "geometry": ("goal_range", "goal_bearing_error"),
}
INTERACTION_GROUPS = tuple(GROUP_COLUMNS)
#: variant -> (selector, feature groups or None for the selector's own map, augmentation)
VARIANTS = {
    "gbm_all": ("interaction_gbm", INTERACTION_GROUPS, ()),
    "gbm_all+plain": ("interaction_gbm", INTERACTION_GROUPS + ("plain",), ()),
    "gbm_noV": ("interaction_gbm", ("approach", "meets", "geometry"), ()),
    "gbm_noApproach": ("interaction_gbm", ("V", "meets", "geometry"), ()),
    "gbm_noMeets": ("interaction_gbm", ("V", "approach", "geometry"), ()),
    "gbm_noGeometry": ("interaction_gbm", ("V", "approach", "meets"), ()),
    "gbm_Vonly": ("interaction_gbm", ("V",), ()),
    "gbm_plain": ("interaction_gbm", ("plain",), ()),
    "mlp_plain": ("mlp", None, ()),
    "mlp_plain_aug": ("mlp", None, ("rotate", "mirror")),
    "mlp_plain_aug_exact": ("mlp", None, ("rotate_exact", "mirror")),
    "mlp_interaction": ("mlp", INTERACTION_GROUPS, ()),
    "paper_mlp": ("paper_mlp", None, ()),
    "paper_mlp_aug": ("paper_mlp", None, ("rotate", "mirror")),
}


def group_mask(n: int, groups) -> np.ndarray:
    """Boolean mask over the interaction feature columns of N vehicles for these groups."""
    wanted = {c for g in groups if g != "plain" for c in GROUP_COLUMNS[g]}
    return np.array([name.split("_", 1)[1] in wanted if name.startswith(("pair", "vehicle"))
                     else name in wanted for name in interaction_feature_names(n)])


class GroupFeatures:
    """A feature map of interaction columns (a mask) and optionally the plain map, in front of a
    selector's model: replaces the selector's ``features`` (same ``score`` path)."""

    def __init__(self, selector, mask, plain: bool, grid, params, plain_map):
        self.selector, self.mask, self.plain = selector, mask, plain
        self.grid, self.params, self.plain_map = grid, params, plain_map

    def __call__(self, states, goals):
        parts = []
        if self.mask.any():
            parts.append(interaction_features(states, goals, self.grid, self.params)[..., self.mask])
        if self.plain:
            parts.append(feature_vector(states, goals, self.plain_map["heading_encoding"],
                                        self.plain_map["reference"]))
        return np.concatenate(parts, axis=-1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", default="/work/main/results")
    ap.add_argument("--settings", nargs="+", default=["v6_r4", "v5_r5"])
    ap.add_argument("--sizes", type=int, nargs="+", default=[5])
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS))
    ap.add_argument("--multiple", type=int, default=1)
    ap.add_argument("--out", default=None, help="CSV of the per-(setting, N) rows and pooled rows")
    args = ap.parse_args(argv)
    config = validate_config(run_config({}))
    selectors = selector_config(config)
    results = Path(args.results)
    plain_map = {"heading_encoding": config["features"]["heading_encoding"],
                 "reference": config["features"].get("reference", "midway")}
    rows = []
    print("variant,setting,N,runs,validation_auc,mean_gap_closed,n_features,fit_s", flush=True)
    for setting in args.settings:
        spec = config["settings"][setting]
        grid = load_value_grid(results / "value_grids" / f"{setting}.npz")
        params = InteractionParams.from_config(selectors["interaction"], spec["speed"],
                                               spec["danger_radius"],
                                               max(config["safety"]["threshold"]))
        for n in args.sizes:
            runs = args.multiple * config["data"]["runs"][str(n)]
            shards = sorted((results / "data" / setting / f"N{n}").glob("shard*.parquet"))
            df = prefix_rows(read_dataset(shards, n), runs)
            states, goals = states_and_goals(df, n)
            cells = {f: read_cell(results / "evaluation" / setting / f"N{n}" / f"fixed{f}.npz")
                     for f in range(n)}
            for variant in args.variants:
                name, groups, augment = VARIANTS[variant]
                seed = selector_seed(config["seed"], setting, n, name)
                selector = make_curve_selector(name, n, config, seed, grid=grid, setting=spec)
                if groups is not None:
                    selector.features = GroupFeatures(selector, group_mask(n, groups),
                                                      "plain" in groups, grid, params, plain_map)
                started = time.perf_counter()
                point = curve_point(selector, (states, goals, df["label"].to_numpy()), cells,
                                    config["training"]["validation_fraction"], seed,
                                    augment=augment)
                row = {"variant": variant, "selector": name,
                       "groups": "+".join(groups) if groups else "own map",
                       "augment": "+".join(augment), "setting": setting, "n_vehicles": str(n),
                       "runs": runs, "validation_auc": point["validation"]["auc"],
                       "mean_gap_closed": point["mean_gap_closed"],
                       "n_features": point["n_features"], "n_cells": len(point["cells"]),
                       "fit_s": time.perf_counter() - started,
                       "_closures": [c["gap_closed"] for c in point["cells"]]}
                rows.append(row)
                print(f"{variant},{setting},{n},{runs},{row['validation_auc']:.4f},"
                      f"{row['mean_gap_closed']:.4f},{row['n_features']},{row['fit_s']:.1f}",
                      flush=True)
    table = pd.DataFrame(rows)
    pooled = []
    for variant, group in table.groupby("variant", sort=False):
        closures = np.concatenate([np.asarray(c, dtype=float) for c in group["_closures"]])
        pooled.append({**{k: group.iloc[0][k] for k in ("variant", "selector", "groups", "augment")},
                       "setting": "all", "n_vehicles": "all", "runs": int(group["runs"].sum()),
                       "validation_auc": float(group["validation_auc"].mean()),
                       "mean_gap_closed": float(np.nanmean(closures)),
                       "n_features": int(group["n_features"].max()),
                       "n_cells": int(group["n_cells"].sum()),
                       "fit_s": float(group["fit_s"].sum())})
    table = pd.concat([table.drop(columns="_closures"), pd.DataFrame(pooled)], ignore_index=True)
    print("\npooled over the cells of every setting and N run:")
    print(pd.DataFrame(pooled)[["variant", "validation_auc", "mean_gap_closed", "n_cells"]]
          .to_string(index=False, float_format=lambda x: f"{x:.3f}"))
    if args.out:
        write_csv_atomic(table.round(6), args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
