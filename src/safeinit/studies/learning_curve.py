"""Learning curves: selectors trained on nested prefixes of a larger data set, scored on the cells.

``docs/method.md`` ("Selectors"), README "Learning curves and ablation". For a training-set size
``M = multiple x data.runs[N]`` (the paper's size times 1, 3, 10, 30) a selector is fitted on the
runs ``0..M-1`` of one (setting, N): run seeds depend on the run index alone
(:mod:`safeinit.datasets.run_shards`), so the first ``M`` runs of a larger set *are* the smaller set and the
curve's points nest. Each point reports the selector's validation AUC (its own held-out split of
the ``M`` runs, :func:`safeinit.selection.selectors.fit_selector`) and, on the stored evaluation cells of that
N (``evaluation/<setting>/N<n>/fixed<f>.npz``, nothing re-simulated), the chosen candidate's
success ``p_s`` per cell and the share of the expected-random -> oracle gap it closes
(:func:`safeinit.evaluation.gap_closed`), with the mean over the cells.

Selectors are built by the selector registry (:mod:`safeinit.selection.registry`,
:func:`make_curve_selector`) from the config's ``selectors`` section (so a change of their
estimator carries over); the models of ``training.models`` (``mlp``, ``logistic``, ``gbm``) on the
configured feature map (``features``), as the rules ``train_<model>`` build them.

A scene selector (``set_net``) trains on scene data (:mod:`safeinit.datasets.scene_shards`), not on runs: its point of size
``multiple`` uses the first ``multiple x selectors.scenes.runs[N]`` scenes (scene seeds are per
scene index, so these nest too), held out the same scenes as the default run (the split of its
first ``selectors.scenes.runs[N]`` scenes, :func:`curve_scene_split`), so its 1x point is the
default's ``set_net``. Every point, of every selector, also reports the within-scene metrics
(top-1 success, its share of the random -> oracle gap, within-scene AUC) on those held-out
scenes.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from safeinit.evaluation.statistics import gap_closed, oracle_choice
from safeinit.core.io import atomic_path
from safeinit.core.schema import section_defaults
from safeinit.core.specs import SpecError
from safeinit.selection.registry import SelectorContext, kind, selector_config
from safeinit.selection.scene_training import (fit_set_selector, split_scenes, take_scenes,
                                               within_scene_report)
from safeinit.selection.selectors import fit_selector

TABLE_COLUMNS = ("setting", "n_vehicles", "selector", "multiple", "runs", "simulations",
                 "train_size", "validation_auc", "held_out_top1_success",
                 "held_out_top1_gap_closed", "held_out_within_scene_auc", "mean_gap_closed",
                 "mean_chosen_p_s", "mean_random_p_s", "mean_oracle_p_s", "n_cells",
                 "train_time_s")


#: keys of the config section ``learning_curve`` and their defaults (the schema's)
DEFAULTS = section_defaults("learning_curve")


def curve_settings(config: Mapping[str, Any]) -> dict | None:
    """The ``learning_curve`` section of a validated config with its defaults filled in and
    checked (None when the section is null or absent); a bad key raises ``ValueError`` naming it."""
    section = config.get("learning_curve")
    if section is None:
        return None
    if not isinstance(section, Mapping):
        raise ValueError("config key 'learning_curve' must be a mapping or null")
    unknown = sorted(set(section) - set(DEFAULTS))
    if unknown:
        raise ValueError(f"config key 'learning_curve': unknown keys {unknown}; known: "
                         f"{sorted(DEFAULTS)}")
    out = {**DEFAULTS, **section}
    for key in ("selectors", "multiples", "n_vehicles"):
        if not isinstance(out[key], list) or not out[key] or len(set(map(str, out[key]))) != len(out[key]):
            raise ValueError(f"config key 'learning_curve.{key}' must be a non-empty list without "
                             f"repeats, got {out[key]!r}")
    curve_runs(1, out["multiples"])
    missing = [n for n in out["n_vehicles"] if n not in config["n_vehicles"]]
    if missing:
        raise ValueError(f"config key 'learning_curve.n_vehicles': {missing} not in n_vehicles")
    cap = out["max_multiple"]
    if not isinstance(cap, Mapping) or any(int(v) != v or v < 1 for v in cap.values()):
        raise ValueError(f"config key 'learning_curve.max_multiple' must map selectors to "
                         f"integers >= 1, got {cap!r}")
    if out["cells"] is not None and not isinstance(out["cells"], str):
        raise ValueError("config key 'learning_curve.cells' must be a folder path or null")
    return out


def curve_runs(base_runs: int, multiples: Sequence[int]) -> list[int]:
    """Training-set sizes ``M = multiple x base_runs`` (runs), in the order given."""
    if int(base_runs) < 1:
        raise ValueError(f"base_runs must be >= 1, got {base_runs}")
    bad = [m for m in multiples if int(m) != m or int(m) < 1]
    if bad:
        raise ValueError(f"learning_curve.multiples must be positive integers, got {bad}")
    return [int(m) * int(base_runs) for m in multiples]


def shard_ranges(total_runs: int, runs_per_shard: int) -> list[tuple[int, int]]:
    """``[start, stop)`` of each shard of runs ``0..total_runs-1``, ``runs_per_shard`` each (the
    last one shorter): the ranges of rule ``data_shard``, so shard ``k`` holds the same runs at
    every total."""
    if int(runs_per_shard) < 1:
        raise ValueError(f"runs_per_shard must be >= 1, got {runs_per_shard}")
    count = math.ceil(int(total_runs) / int(runs_per_shard))
    return [(k * runs_per_shard, min((k + 1) * runs_per_shard, int(total_runs)))
            for k in range(count)]


def shards_for(runs: int, runs_per_shard: int) -> int:
    """Number of leading shards that hold runs ``0..runs-1`` when every shard is full but the
    last of the largest set; ``runs`` must be a multiple of ``runs_per_shard`` or lie in the last
    shard, so that a prefix of shards is exactly the first ``runs`` runs (checked by
    :func:`prefix_rows`)."""
    return math.ceil(int(runs) / int(runs_per_shard))


def prefix_rows(df: pd.DataFrame, runs: int) -> pd.DataFrame:
    """The runs ``0..runs-1`` of a shard table (sorted by ``run_index``); an error when the table
    lacks any of them."""
    out = df[df["run_index"] < int(runs)].sort_values("run_index", kind="stable")
    if len(out) != int(runs) or (out["run_index"].to_numpy() != np.arange(int(runs))).any():
        raise ValueError(f"the shards hold {len(out)} of the runs 0..{int(runs) - 1}")
    return out.reset_index(drop=True)


def curve_scene_split(scenes: Mapping[str, np.ndarray], base: int, multiple: int,
                      validation_fraction: float, seed, setting: str, n: int):
    """``(train, held_out)`` scenes of a scene-data point of size ``multiple``: held out, the
    default run's held-out scenes (:func:`safeinit.selection.scene_training.split_scenes` of the first
    ``base`` scenes); training, the rest of those and the scenes ``base .. multiple x base - 1``.
    ``scenes`` holds (at least) the first ``multiple x base`` scenes in scene order."""
    total = int(multiple) * int(base)
    index = np.asarray(scenes["scene_index"])
    if len(index) < total or (index[:total] != np.arange(total)).any():
        raise ValueError(f"the scene shards hold {len(index)} scenes, not the scenes 0..{total - 1}")
    train_idx, val_idx = split_scenes(int(base), validation_fraction, seed, setting, n)
    train_idx = np.concatenate([train_idx, np.arange(int(base), total)])
    return take_scenes(scenes, train_idx), take_scenes(scenes, val_idx)


def make_curve_selector(name: str, n: int, config: Mapping[str, Any], random_state: int,
                        grid=None, setting=None):
    """An unfitted selector ``name`` of N vehicles from the registry (module docstring); one on
    the interaction or scene features needs ``grid`` and the ``setting`` (``{speed,
    danger_radius}``)."""
    try:
        entry = kind(name)
    except SpecError as error:
        raise ValueError(f"learning_curve.selectors: {error}") from None
    if not (entry.trained or entry.data == "model"):
        raise ValueError(f"learning_curve.selectors: {name!r} is not trained, it has no curve")
    if "interaction" in entry.sections and (grid is None or setting is None):
        raise ValueError(f"learning_curve.selectors: {name} needs the value grid and the setting")
    return entry.build(SelectorContext(
        n=int(n), random_state=random_state, training=config["training"],
        selectors=selector_config(config), features=config["features"], grid=grid,
        setting=setting, conflict_level=max(config["safety"]["threshold"]),
        torch_threads=int(config["training"]["mlp"]["torch_threads"])))


def cell_metrics(selector, cells: Mapping[int, Mapping[str, np.ndarray]]) -> list[dict]:
    """Per stored cell (``{n_fixed: cell arrays}``, :func:`safeinit.evaluation.selector_tables.read_cell`):
    the chosen candidate's ``p_s`` (%), the expected-random and oracle ``p_s`` (%) and the share
    of the gap closed."""
    rows = []
    for n_fixed, cell in sorted(cells.items()):
        success = np.asarray(cell["success"], dtype=bool)
        runs = np.arange(success.shape[0])
        scores = selector.score(cell["candidates"], cell["goals"], cell["fixed_mask"])
        choice = np.argmax(np.asarray(scores, dtype=float), axis=1)
        chosen = 100.0 * success[runs, choice].mean()
        expected = 100.0 * success.mean()
        oracle = 100.0 * success[runs, oracle_choice(success, cell["violations"])].mean()
        rows.append({"n_fixed": int(n_fixed), "chosen_p_s": chosen, "random_p_s": expected,
                     "oracle_p_s": oracle, "gap_closed": gap_closed(chosen, expected, oracle)})
    return rows


def curve_point(selector, runs, cells, validation_fraction: float, random_state: int, *,
                augment: Sequence[str] = (), held_out=None) -> dict:
    """Fit ``selector`` on ``runs`` = ``(states[M, N, 3], goals[M, N, 2], labels[M])`` and score
    it on ``cells``: the fit report of
    :func:`safeinit.selection.selectors.fit_selector` plus ``cells`` (:func:`cell_metrics`), the means
    over the cells (NaN cells left out of the closure) and, with ``held_out`` scenes,
    ``within_scene`` (:func:`safeinit.selection.scene_training.within_scene_report`)."""
    states, goals, labels = runs
    report = fit_selector(selector, states, goals, labels, validation_fraction, random_state,
                          augment=augment)
    report["simulations"] = int(len(labels))
    return _scored(report, selector, cells, held_out)


def scene_curve_point(selector, train_scenes, held_out, cells) -> dict:
    """Fit a scene-data selector (``set_net``) on ``train_scenes``, its validation set the
    ``held_out`` scenes (:func:`safeinit.selection.scene_training.fit_set_selector`), and score it as
    :func:`curve_point` does; ``simulations`` counts every simulated training candidate."""
    report = fit_set_selector(selector, train_scenes, held_out)
    success = np.asarray(train_scenes["success"])
    report["dataset"]["train_size"] = int(success.size)
    report["simulations"] = int(success.size)
    return _scored(report, selector, cells, held_out)


def _scored(report: dict, selector, cells, held_out) -> dict:
    rows = cell_metrics(selector, cells)
    closure = np.array([r["gap_closed"] for r in rows], dtype=float)
    report.update(cells=rows,
                  mean_gap_closed=float(np.nanmean(closure)) if np.isfinite(closure).any()
                  else float("nan"),
                  mean_chosen_p_s=float(np.mean([r["chosen_p_s"] for r in rows])),
                  mean_random_p_s=float(np.mean([r["random_p_s"] for r in rows])),
                  mean_oracle_p_s=float(np.mean([r["oracle_p_s"] for r in rows])))
    if held_out is not None:
        report["within_scene"] = within_scene_report(selector, held_out)
    return report


def curve_table(points: Sequence[Mapping[str, Any]]) -> pd.DataFrame:
    """One row per point (its report with ``setting``, ``n_vehicles``, ``multiple``, ``runs``
    added), sorted by setting, N, selector and size, rounded to 6 decimals."""
    nan = float("nan")
    rows = [{"setting": p["setting"], "n_vehicles": int(p["n_vehicles"]),
             "selector": p["selector"], "multiple": int(p["multiple"]), "runs": int(p["runs"]),
             "simulations": int(p.get("simulations", p["runs"])),
             "train_size": int(p["dataset"]["train_size"]),
             "validation_auc": float(p["validation"]["auc"]),
             "held_out_top1_success": float(p.get("within_scene", {}).get("top1_success", nan)),
             "held_out_top1_gap_closed": float(p.get("within_scene", {})
                                               .get("top1_gap_closed", nan)),
             "held_out_within_scene_auc": float(p.get("within_scene", {})
                                                .get("within_scene_auc", nan)),
             "mean_gap_closed": float(p["mean_gap_closed"]),
             "mean_chosen_p_s": float(p["mean_chosen_p_s"]),
             "mean_random_p_s": float(p["mean_random_p_s"]),
             "mean_oracle_p_s": float(p["mean_oracle_p_s"]), "n_cells": len(p["cells"]),
             "train_time_s": float(p["train_time_s"])} for p in points]
    df = pd.DataFrame(rows, columns=list(TABLE_COLUMNS))
    df = df.sort_values(["setting", "n_vehicles", "selector", "runs"], kind="stable")
    return df.reset_index(drop=True).round(6)


def plot_curves(table: pd.DataFrame, path, title: str = "") -> None:
    """Validation AUC, held-out within-scene top-1 success and mean gap closed against the
    simulations spent on training data (log x; a run is one, a scene ``L``), one line per
    (selector, N); written atomically (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt


    columns = ("validation_auc", "held_out_top1_success", "mean_gap_closed")
    labels = ("validation AUC", "held-out scenes: top-1 success",
              "mean share of the random -> oracle gap closed")
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for (name, n), group in table.groupby(["selector", "n_vehicles"], sort=True):
        for ax, column in zip(axes, columns):
            ax.plot(group["simulations"], group[column], marker="o", label=f"{name} (N={n})")
    for ax, ylabel in zip(axes, labels):
        ax.set_xscale("log")
        ax.set_xlabel("simulations in the training data")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    axes[1].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=90)
    plt.close(fig)


def readme_table(table: pd.DataFrame) -> str:
    """Markdown: one row per (setting, N, selector), one column per size with ``AUC / top-1 /
    closure`` (validation AUC, held-out within-scene top-1 success, mean gap closed; ``-`` for a
    missing number)."""
    sizes = sorted(table["multiple"].unique())
    lines = ["| setting | N | selector | " + " | ".join(f"{m}x" for m in sizes) + " |",
             "|---|---|---|" + "---|" * len(sizes)]
    for (setting, n, name), group in table.groupby(["setting", "n_vehicles", "selector"],
                                                   sort=True):
        by = {int(r["multiple"]): r for _, r in group.iterrows()}
        def entry(r):
            top1 = r.get("held_out_top1_success", float("nan"))
            top1 = "-" if pd.isna(top1) else f"{top1:.3f}"
            return f"{r['validation_auc']:.3f} / {top1} / {r['mean_gap_closed']:.2f}"

        cells = [entry(by[m]) if m in by else "-" for m in sizes]
        lines.append(f"| {setting} | {n} | {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    """``python -m safeinit.studies.learning_curve TABLES_DIR``: the README table of every
    ``*_learning_curve.csv`` there (validation AUC / mean gap closed per size)."""
    import argparse
    from pathlib import Path

    ap = argparse.ArgumentParser(prog="safeinit learning-curve", description=main.__doc__,
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("tables", help="the folder of *_learning_curve.csv")
    args = ap.parse_args(argv)
    paths = sorted(Path(args.tables).glob("*_learning_curve.csv"))
    if not paths:
        raise SystemExit(f"{args.tables}: no *_learning_curve.csv")
    print(readme_table(pd.concat([pd.read_csv(p) for p in paths], ignore_index=True)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
