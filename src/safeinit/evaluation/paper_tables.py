"""The evaluation's tables: the long table of cells, the paper's layout (Tables I and II), the
paper's transcription and the comparison with it, and atomic CSV writing."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from safeinit.core.io import atomic_path

__all__ = [
    "PAPER_TABLES_PATH",
    "long_table",
    "paper_layout_table",
    "paper_layout_columns",
    "load_paper_tables",
    "comparison_table",
    "write_csv_atomic",
]

#: The transcription of the paper's Tables I (v6_r4) and II (v5_r5).
PAPER_TABLES_PATH = Path(__file__).resolve().parents[1] / "data" / "paper_tables.csv"

_CELL_KEYS = ("setting", "n_vehicles", "n_fixed")
_PAPER_COLUMNS = ("setting", "n_vehicles", "n_fixed", "strategy", "p_s", "N_col")
_DASH = "-"


# --------------------------------------------------------------------------------------------
# tables
# --------------------------------------------------------------------------------------------
def _check_unique_cells(df: pd.DataFrame, keys: Sequence[str], what: str) -> None:
    dup = df.duplicated(subset=list(keys), keep=False)
    if dup.any():
        bad = df.loc[dup, list(keys)].drop_duplicates().to_dict("records")
        raise ValueError(f"{what}: duplicate cells {bad}")


def long_table(cells: Iterable[Mapping]) -> pd.DataFrame:
    """One row per cell: ``setting, n_vehicles, n_fixed`` first, then every other key of the cell
    dicts (the :func:`cell_metrics` keys and any timing fields) in first-seen order; sorted by
    ``(setting, n_vehicles, n_fixed)`` with a fresh 0..n-1 index. Duplicate cells are an error.
    """
    records = [dict(c) for c in cells]
    for rec in records:
        missing = [k for k in _CELL_KEYS if k not in rec]
        if missing:
            raise ValueError(f"cell is missing {missing}: {sorted(rec)[:6]}...")
    if not records:
        return pd.DataFrame(columns=list(_CELL_KEYS))
    df = pd.DataFrame.from_records(records)
    df["setting"] = df["setting"].astype(str)
    df["n_vehicles"] = df["n_vehicles"].astype(np.int64)
    df["n_fixed"] = df["n_fixed"].astype(np.int64)
    _check_unique_cells(df, _CELL_KEYS, "long_table")
    rest = [c for c in df.columns if c not in _CELL_KEYS]
    df = df[list(_CELL_KEYS) + rest]
    return df.sort_values(list(_CELL_KEYS), kind="mergesort").reset_index(drop=True)


def paper_layout_columns(max_fixed: int = 5) -> list[str]:
    """``['N', 'strategy', 'N_fixed=0 p_s', 'N_fixed=0 N_col_per_run', ...,
    'N_fixed=<max> N_col_per_run']``."""
    cols = ["N", "strategy"]
    for f in range(max_fixed + 1):
        cols += [f"N_fixed={f} p_s", f"N_fixed={f} N_col_per_run"]
    return cols


def paper_layout_table(long_df: pd.DataFrame, setting: str,
                       n_vehicles_list: Sequence[int] = (4, 5, 6),
                       max_fixed: int | None = None) -> pd.DataFrame:
    """One setting laid out like the paper's Tables I / II, every entry a string.

    Rows: for each N of ``n_vehicles_list``, ``Learned`` then ``Random`` (columns ``N`` and
    ``strategy``). Columns (:func:`paper_layout_columns`): ``N_fixed=f p_s`` (percent, 1 decimal)
    and ``N_fixed=f N_col_per_run`` (violations per run, the unit of the paper's printed
    ``N_col``, 3 decimals) for f = 0..max_fixed. ``max_fixed`` defaults to
    ``max(n_vehicles_list) - 1``, so every N_fixed of every N has a column; a smaller value is an
    error (it would drop cells). ``-`` where ``N_fixed >= N`` and where the cell is not in
    ``long_df``.
    """
    largest = max(int(n) for n in n_vehicles_list) - 1 if len(n_vehicles_list) else 0
    if max_fixed is None:
        max_fixed = largest
    elif max_fixed < largest:
        raise ValueError(f"paper_layout_table: max_fixed={max_fixed} drops the N_fixed columns "
                         f"{max_fixed + 1}..{largest} of N = {max(n_vehicles_list)}")
    sub = long_df[long_df["setting"].astype(str) == str(setting)]
    _check_unique_cells(sub, _CELL_KEYS, "paper_layout_table")
    lookup = {(int(r["n_vehicles"]), int(r["n_fixed"])): r for r in sub.to_dict("records")}
    rows = []
    for n in n_vehicles_list:
        for label, prefix in (("Learned", "learned"), ("Random", "random")):
            row = [str(int(n)), label]
            for f in range(max_fixed + 1):
                rec = lookup.get((int(n), f)) if f < n else None
                if rec is None:
                    row += [_DASH, _DASH]
                else:
                    row += [f"{float(rec[prefix + '_p_s']):.1f}",
                            f"{float(rec[prefix + '_violations_per_run']):.3f}"]
            rows.append(row)
    return pd.DataFrame(rows, columns=paper_layout_columns(max_fixed), dtype=object)


def load_paper_tables(path: str | os.PathLike | None = None) -> pd.DataFrame:
    """The paper's Tables I and II, long format: ``setting, n_vehicles, n_fixed, strategy, p_s,
    N_col`` (strategy in {learned, random}; p_s in percent; N_col as printed in the paper)."""
    p = Path(path) if path is not None else PAPER_TABLES_PATH
    df = pd.read_csv(p, dtype={"setting": str, "strategy": str, "n_vehicles": np.int64,
                               "n_fixed": np.int64, "p_s": float, "N_col": float})
    if tuple(df.columns) != _PAPER_COLUMNS:
        raise ValueError(f"{p}: columns {list(df.columns)} != {list(_PAPER_COLUMNS)}")
    if not set(df["strategy"]) <= {"learned", "random"}:
        raise ValueError(f"{p}: unknown strategy in {sorted(set(df['strategy']))}")
    _check_unique_cells(df, ("setting", "n_vehicles", "n_fixed", "strategy"), str(p))
    return df


def comparison_table(long_df: pd.DataFrame, paper_df: pd.DataFrame) -> pd.DataFrame:
    """Ours beside the paper's, one row per cell present in both (inner join), sorted.

    Columns: ``setting, n_vehicles, n_fixed``, then for strategy in (learned, random):
    ``ours_<s>_p_s, paper_<s>_p_s, ours_<s>_N_col_per_run, paper_<s>_N_col_per_run``;
    then ``ours_diff_p_s, paper_diff_p_s, direction_agrees_p_s, ours_diff_N_col_per_run,
    paper_diff_N_col_per_run, direction_agrees_N_col_per_run, ours_mcnemar_p``.

    ``N_col_per_run`` is violations per run: ours is total violations / N_runs
    (``violations_per_run`` of the long table), the paper's is the ``N_col`` printed in its
    tables, whose magnitudes are a per-run count (``docs/method.md``, "Metrics"); the text's
    definition (/ N as well) stays in the long table as ``N_col``.

    ``*_diff_*`` = learned - random. ``direction_agrees_*`` is True when the sign of that
    difference (-1, 0, +1) is the same in ours and the paper's (for p_s positive means learned
    better, for N_col negative does).
    """
    wide = paper_df.pivot(index=list(_CELL_KEYS), columns="strategy", values=["p_s", "N_col"])
    paper = pd.DataFrame({
        "paper_learned_p_s": wide[("p_s", "learned")],
        "paper_random_p_s": wide[("p_s", "random")],
        "paper_learned_N_col": wide[("N_col", "learned")],
        "paper_random_N_col": wide[("N_col", "random")],
    }).reset_index()
    ours_cols = {f"{s}_{m}": f"ours_{s}_{m}" for s in ("learned", "random")
                 for m in ("p_s", "violations_per_run")}
    ours = long_df[list(_CELL_KEYS) + list(ours_cols) + ["mcnemar_p"]].rename(
        columns={**ours_cols, "mcnemar_p": "ours_mcnemar_p"})
    ours = ours.astype({"setting": str, "n_vehicles": np.int64, "n_fixed": np.int64})
    paper = paper.astype({"setting": str, "n_vehicles": np.int64, "n_fixed": np.int64})
    df = ours.merge(paper, on=list(_CELL_KEYS), how="inner", validate="one_to_one")

    out = df[list(_CELL_KEYS)].copy()
    for s in ("learned", "random"):
        out[f"ours_{s}_p_s"] = df[f"ours_{s}_p_s"].astype(float)
        out[f"paper_{s}_p_s"] = df[f"paper_{s}_p_s"].astype(float)
        out[f"ours_{s}_N_col_per_run"] = df[f"ours_{s}_violations_per_run"].astype(float)
        out[f"paper_{s}_N_col_per_run"] = df[f"paper_{s}_N_col"].astype(float)
    for m in ("p_s", "N_col_per_run"):
        ours_d = out[f"ours_learned_{m}"] - out[f"ours_random_{m}"]
        paper_d = out[f"paper_learned_{m}"] - out[f"paper_random_{m}"]
        out[f"ours_diff_{m}"] = ours_d
        out[f"paper_diff_{m}"] = paper_d
        out[f"direction_agrees_{m}"] = (np.sign(ours_d.to_numpy()) ==
                                        np.sign(paper_d.to_numpy())).astype(bool)
    out["ours_mcnemar_p"] = df["ours_mcnemar_p"].astype(float)
    return out.sort_values(list(_CELL_KEYS), kind="mergesort").reset_index(drop=True)


def write_csv_atomic(df: pd.DataFrame, path: str | os.PathLike,
                     float_format: str = "%.6g") -> Path:
    """Write ``df`` (no index) to ``path`` atomically (:func:`safeinit.core.io.atomic_path`). Floats
    use ``float_format`` and lines end with ``\\n``, so identical frames give byte-identical
    files. Returns the path."""
    path = Path(path)
    with atomic_path(path, suffix=".csv") as tmp:
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            df.to_csv(fh, index=False, float_format=float_format, lineterminator="\n")
    return path
