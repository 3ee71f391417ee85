"""The protocol study: the exact expected-random ``p_s`` of every cell under each reading of the
evaluation protocol, beside the paper's random rows (``docs/method.md``, "Evaluation protocol").

No model is involved. For one reading (``ScenarioParams.protocol``) and one cell
``(setting, N, N_fixed)`` the runs are drawn by :func:`safeinit.evaluation.cells.draw_cell`, so run ``r``
uses exactly the generators of evaluation run ``r``: under the reading the evaluation uses and
with the same ``L`` (``evaluation.n_candidates``), the study's first ``evaluation.n_runs`` runs
*are* the evaluation's runs, and their mean success is the evaluation's ``expected_random_p_s``.
Every candidate of every run is simulated; a run's expected-random success is the fraction of
its ``L`` candidates that succeed, and the cell's ``expected_random_p_s`` is 100 x the mean of
that fraction over runs (percent). The readings share slots and goals run by run (the draw order
does not depend on the reading), so their differences are not sampling noise in the scenarios.

Tables: :func:`study_table` (one row per reading and cell, with the paper's random ``p_s`` and
the difference) and :func:`study_summary` (RMS and mean of that difference per reading and
setting, and over both settings). :func:`plot_study` draws random ``p_s`` against N_fixed, one
line per reading, the paper's as points.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from safeinit.evaluation.cells import Cell
from safeinit.core.io import atomic_path

__all__ = ["study_cell", "study_table", "study_summary", "plot_study", "STUDY_COLUMNS",
           "SUMMARY_COLUMNS"]

STUDY_COLUMNS = ("protocol", "setting", "n_vehicles", "n_fixed", "n_runs", "n_candidates",
                 "expected_random_p_s", "expected_random_p_s_se", "paper_random_p_s",
                 "diff_p_s", "oracle_p_s", "expected_random_violations_per_run",
                 "expected_random_timeout_runs")
SUMMARY_COLUMNS = ("protocol", "setting", "n_cells", "rms_diff_p_s", "mean_diff_p_s",
                   "max_abs_diff_p_s")
_CELL = ["setting", "n_vehicles", "n_fixed"]


def study_cell(cell: Cell, protocol: str, *, n_runs: int, n_candidates: int) -> dict:
    """Simulate every candidate of ``n_runs`` runs of one cell under ``protocol``; return a dict:

    - ``expected_random_p_s``: 100 x mean over runs of the fraction of successful candidates (%);
    - ``expected_random_p_s_se``: its standard error over runs (percentage points);
    - ``oracle_p_s``: percent of runs with at least one successful candidate;
    - ``expected_random_violations_per_run``: mean over runs and candidates of the violations;
    - ``expected_random_timeout_runs``: expected number of runs (of ``n_runs``) ending with some
      vehicle still flying at ``t_max`` (sum over runs of the timed-out fraction of candidates);

    plus the keys ``protocol, setting, n_vehicles, n_fixed, n_runs, n_candidates``.
    ``cell`` is a :class:`safeinit.evaluation.cells.Cell` (the protocol of its
    ``scenario_params`` is replaced by ``protocol``); ``n_candidates`` is L.
    """
    cell = replace(cell, scenario_params=replace(cell.scenario_params, protocol=protocol))
    _, goals, candidates, _, _ = cell.draw(n_runs, n_candidates)
    result = cell.simulate_candidates(goals, candidates)
    success = result.success.reshape(n_runs, n_candidates)
    fraction = success.mean(axis=1)
    se = float(100.0 * fraction.std(ddof=1) / np.sqrt(n_runs)) if n_runs > 1 else float("nan")
    return {
        "protocol": protocol, "setting": cell.setting, "n_vehicles": int(cell.n),
        "n_fixed": int(cell.n_fixed), "n_runs": int(n_runs), "n_candidates": int(n_candidates),
        "expected_random_p_s": float(100.0 * fraction.mean()),
        "expected_random_p_s_se": se,
        "oracle_p_s": float(100.0 * success.any(axis=1).mean()),
        "expected_random_violations_per_run": float(result.violations.mean()),
        "expected_random_timeout_runs": float(
            result.timeout.reshape(n_runs, n_candidates).mean(axis=1).sum()),
    }


def study_table(cells: Iterable[Mapping], paper_df: pd.DataFrame) -> pd.DataFrame:
    """One row per (reading, cell), columns :data:`STUDY_COLUMNS`, sorted by reading (in
    first-seen order), setting, N, N_fixed. ``paper_random_p_s`` is the paper's random row
    (``evaluation.load_paper_tables``; NaN where the paper has no such cell, e.g. N = 3) and
    ``diff_p_s`` = ``expected_random_p_s - paper_random_p_s`` (percentage points)."""
    df = pd.DataFrame.from_records([dict(c) for c in cells])
    if df.empty:
        return pd.DataFrame(columns=list(STUDY_COLUMNS))
    order = list(dict.fromkeys(df["protocol"]))
    if df.duplicated(subset=["protocol"] + _CELL).any():
        raise ValueError("study_table: duplicate (protocol, setting, N, N_fixed) cells")
    paper = paper_df[paper_df["strategy"] == "random"][_CELL + ["p_s"]].rename(
        columns={"p_s": "paper_random_p_s"})
    df = df.astype({"setting": str, "n_vehicles": np.int64, "n_fixed": np.int64})
    paper = paper.astype({"setting": str, "n_vehicles": np.int64, "n_fixed": np.int64})
    df = df.merge(paper, on=_CELL, how="left", validate="many_to_one")
    df["diff_p_s"] = df["expected_random_p_s"] - df["paper_random_p_s"]
    df["_order"] = df["protocol"].map({p: i for i, p in enumerate(order)})
    df = df.sort_values(["_order"] + _CELL, kind="mergesort").drop(columns="_order")
    return df[list(STUDY_COLUMNS)].reset_index(drop=True)


def study_summary(table: pd.DataFrame) -> pd.DataFrame:
    """Per reading and setting, and per reading over every setting (``setting = "all"``): the
    number of cells the paper has (``n_cells``), the RMS, the mean and the largest absolute value
    of ``diff_p_s`` over them (percentage points). Columns :data:`SUMMARY_COLUMNS`."""
    rows = []
    with_paper = table.dropna(subset=["paper_random_p_s"])
    for protocol in dict.fromkeys(table["protocol"]):
        sub = with_paper[with_paper["protocol"] == protocol]
        groups = [(s, sub[sub["setting"] == s]) for s in sorted(set(sub["setting"]))]
        for setting, part in groups + [("all", sub)]:
            d = part["diff_p_s"].to_numpy(dtype=float)
            rows.append({"protocol": protocol, "setting": setting, "n_cells": int(d.size),
                         "rms_diff_p_s": float(np.sqrt(np.mean(d ** 2))) if d.size else np.nan,
                         "mean_diff_p_s": float(d.mean()) if d.size else np.nan,
                         "max_abs_diff_p_s": float(np.abs(d).max()) if d.size else np.nan})
    return pd.DataFrame(rows, columns=list(SUMMARY_COLUMNS))


def plot_study(table: pd.DataFrame, path, default_protocol: str | None = None,
               n_vehicles: Sequence[int] | None = None) -> None:
    """Random ``p_s`` (%) against N_fixed: one panel per (setting, N), one line per reading
    (the default reading, if given, drawn thicker), the paper's random row as black points.
    Writes a PNG to ``path`` atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt


    settings = sorted(set(table["setting"]))
    ns = sorted(set(table["n_vehicles"])) if n_vehicles is None else list(n_vehicles)
    fig, axes = plt.subplots(len(settings), len(ns), figsize=(3.2 * len(ns), 2.8 * len(settings)),
                             squeeze=False, sharey=True)
    for i, setting in enumerate(settings):
        for j, n in enumerate(ns):
            ax = axes[i][j]
            cell = table[(table["setting"] == setting) & (table["n_vehicles"] == n)]
            for protocol in dict.fromkeys(table["protocol"]):
                part = cell[cell["protocol"] == protocol].sort_values("n_fixed")
                ax.errorbar(part["n_fixed"], part["expected_random_p_s"],
                            yerr=1.96 * part["expected_random_p_s_se"], marker="o", ms=3,
                            capsize=2, lw=2.5 if protocol == default_protocol else 1.2,
                            label=protocol + (" (default)" if protocol == default_protocol else ""))
            paper = cell.drop_duplicates(subset=["n_fixed"]).dropna(subset=["paper_random_p_s"])
            if len(paper):
                ax.plot(paper["n_fixed"], paper["paper_random_p_s"], "ks", ms=5, label="paper")
            ax.set_title(f"{setting}, N = {n}")
            ax.set_xlabel("N_fixed")
            ax.set_xticks(range(int(n)))
            if j == 0:
                ax.set_ylabel("random p_s (%)")
            ax.grid(alpha=0.3)
    # every panel's entries, once each: the first panel may lack the paper's points (no N = 3)
    legend = {}
    for ax in axes.flat:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            legend.setdefault(label, handle)
    fig.legend(list(legend.values()), list(legend), loc="lower center", ncol=len(legend),
               fontsize=8)
    fig.suptitle("Expected-random success per protocol reading vs the paper's random rows")
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
