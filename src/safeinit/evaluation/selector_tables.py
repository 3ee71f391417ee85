"""Every selector scored on the stored evaluation cells: choices, metrics, tables, the README table.

``docs/method.md`` ("Selectors"). Rule ``evaluate_cell`` simulated every candidate of every run
and stored them in ``evaluation/<setting>/N<n>/fixed<f>.npz``; a selector's choice of each run
is therefore judged on known outcomes, nothing is re-simulated, and every selector sees the same
candidates and outcomes (a paired design).

Choices per cell:

- a learned selector (``safeinit.selection.selectors``): argmax of its scores;
- ``random``: the cell's stored random choice;
- ``rollout``: simulate every candidate and take a successful one (fewest violations, lowest
  index): :func:`safeinit.evaluation.oracle_choice` on the stored outcomes, which are exactly what
  an online rollout with the same controller would simulate;
- ``hybrid_k``: the ``k`` best candidates of the base learned selector (``selectors.hybrid_base``),
  then rollout of those ``k``.

Online time per cell (s), in ``<setting>_selectors_online_timing.csv`` (kept apart from the
deterministic table, as ``*_online_timing.csv`` is for the learned choice, so the table itself is
reproducible): measured for a learned selector (scoring and choosing every candidate of the cell,
:func:`safeinit.selection.selectors.timed_choice`); *estimated* for ``rollout`` as ``R x L x c`` and for
``hybrid_k`` as the base selector's time plus ``R x k x c``, with ``c`` the measured simulation
time of one candidate (one thread; the mean over the cell's first ``selectors.timing_runs`` runs,
simulated once more only to time them); 0 for ``random``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from safeinit.evaluation.statistics import gap_closed, mcnemar_exact, oracle_choice, wilson_interval
from safeinit.evaluation.cell_files import read_cell_runs
from safeinit.selection.registry import REFERENCE_SELECTOR
from safeinit.selection.selectors import timed_choice
from safeinit.sim.simulator import simulate

CELL_ARRAYS = ("candidates", "goals", "fixed_mask", "success", "violations", "random_choice")
_DECIMALS = 6


def read_cell(path) -> dict:
    """The arrays of one stored evaluation cell (``evaluate_cell``'s ``.npz``), its checksum
    verified and its arrays checked (:func:`safeinit.evaluation.cell_files.read_cell_runs`)."""
    return read_cell_runs(path, CELL_ARRAYS)


def hybrid_choice(scores, success, violations, k: int) -> np.ndarray:
    """Rollout among the ``k`` highest-scoring candidates of each run: the successful one with the
    fewest violations among them (else the fewest violations), ties to the higher score, then the
    lowest index."""
    scores = np.asarray(scores, dtype=float)
    runs, n_cand = scores.shape
    k = int(min(max(k, 1), n_cand))
    # stable sort of -scores: equal scores keep index order
    top = np.argsort(-scores, axis=1, kind="stable")[:, :k]
    rows = np.arange(runs)[:, None]
    sub = oracle_choice(np.asarray(success)[rows, top], np.asarray(violations)[rows, top])
    return top[np.arange(runs), sub].astype(np.int64)


def cell_choices(cell: Mapping[str, np.ndarray], learned_scores: Mapping[str, np.ndarray],
                 hybrid_base: str | None, hybrid_k: Sequence[int]) -> dict[str, np.ndarray]:
    """Choices ``[R]`` of every selector on one cell: the learned ones from their scores, then
    ``random``, ``rollout`` and ``hybrid_<k>`` (when ``hybrid_base`` is among the learned)."""
    choices = {name: np.argmax(np.asarray(s, dtype=float), axis=1).astype(np.int64)
               for name, s in learned_scores.items()}
    choices["random"] = np.asarray(cell["random_choice"], dtype=np.int64)
    choices["rollout"] = oracle_choice(cell["success"], cell["violations"])
    if hybrid_base in learned_scores:
        for k in hybrid_k:
            choices[f"hybrid_{int(k)}"] = hybrid_choice(learned_scores[hybrid_base],
                                                        cell["success"], cell["violations"], k)
    return choices


def selector_rows(setting: str, n: int, n_fixed: int, cell: Mapping[str, np.ndarray],
                  choices: Mapping[str, np.ndarray], confidence: float, *,
                  reference: str = REFERENCE_SELECTOR, gap_top: str | None = None) -> list[dict]:
    """One row per selector of one cell: ``p_s`` with its Wilson interval, violations per run,
    the expected-random and oracle ``p_s``, ``gap_closed`` (the definition of ``*_cells.csv``),
    and McNemar against ``reference`` (``b``: selector succeeds and the reference fails, ``c``:
    the reverse, exact two-sided p; empty when the reference is not among the choices).

    ``gap_top``: the selector whose ``p_s`` tops the gap (column ``top_p_s``) in place of the
    oracle."""
    success = np.asarray(cell["success"], dtype=bool)
    violations = np.asarray(cell["violations"], dtype=float)
    runs = np.arange(success.shape[0])
    expected = 100.0 * success.mean()
    oracle = 100.0 * success[runs, oracle_choice(success, cell["violations"])].mean()
    top = oracle if gap_top is None else 100.0 * success[runs, choices[gap_top]].mean()
    reference = choices.get(reference)
    rows = []
    for name, choice in choices.items():
        ok = success[runs, choice]
        k = int(ok.sum())
        low, high = wilson_interval(k, len(ok), confidence)
        row = {"setting": setting, "selector": name, "n_vehicles": str(n),
               "n_fixed": str(n_fixed), "n_runs": len(ok), "n_success": k,
               "p_s": 100.0 * k / len(ok), "p_s_low": 100.0 * low, "p_s_high": 100.0 * high,
               "violations_per_run": float(violations[runs, choice].mean()),
               "expected_random_p_s": expected, "oracle_p_s": oracle}
        if gap_top is not None:
            row["top_p_s"] = top
        row["gap_closed"] = gap_closed(100.0 * k / len(ok), expected, top)
        if reference is not None:
            ref = success[runs, reference]
            b, c = int(np.count_nonzero(ok & ~ref)), int(np.count_nonzero(ref & ~ok))
            row.update(mcnemar_b=b, mcnemar_c=c, mcnemar_p=mcnemar_exact(b, c))
        rows.append(row)
    return rows


def pooled_rows(cell_rows: pd.DataFrame, confidence: float,
                keys: Sequence[str] = ("setting",)) -> list[dict]:
    """A pooled row per (``keys``, selector) over its cells (``n_vehicles = n_fixed = all``):
    ``p_s`` and violations per run over all runs, Wilson interval of the pooled count, the
    run-weighted means of the reference ``p_s`` columns, ``gap_closed`` the **mean over the
    cells** of the per-cell share (cells with NaN left out), McNemar exact on the discordant
    counts summed over the cells."""
    out = []
    keys = list(keys)
    for values, group in cell_rows.groupby([*keys, "selector"], sort=False):
        n_runs, k = int(group["n_runs"].sum()), int(group["n_success"].sum())
        low, high = wilson_interval(k, n_runs, confidence)
        runs = group["n_runs"].to_numpy(dtype=float)

        def weighted(column):
            return float((group[column] * runs).sum() / runs.sum())

        row = {**dict(zip(keys, values[:-1])), "selector": values[-1], "n_vehicles": "all",
               "n_fixed": "all", "n_runs": n_runs, "n_success": k, "p_s": 100.0 * k / n_runs,
               "p_s_low": 100.0 * low, "p_s_high": 100.0 * high}
        for column in ("violations_per_run", "expected_random_p_s", "oracle_p_s", "top_p_s"):
            if column in group:
                row[column] = weighted(column)
        row["gap_closed"] = (float(np.nanmean(group["gap_closed"].to_numpy(dtype=float)))
                             if group["gap_closed"].notna().any() else float("nan"))
        if "mcnemar_b" in group:
            b, c = int(group["mcnemar_b"].sum()), int(group["mcnemar_c"].sum())
            row.update(mcnemar_b=b, mcnemar_c=c, mcnemar_p=mcnemar_exact(b, c))
        out.append(row)
    return out


def selectors_table(cell_rows: Sequence[dict], confidence: float,
                    keys: Sequence[str] = ("setting",)) -> pd.DataFrame:
    """The per-cell rows and then the pooled rows (:func:`pooled_rows` over ``keys``), rounded to
    6 decimals (p-values not: they are written with 6 significant digits, so a tiny one stays
    readable)."""
    df = pd.DataFrame(list(cell_rows))
    df = pd.concat([df, pd.DataFrame(pooled_rows(df, confidence, keys))], ignore_index=True)
    return rounded_table(df)


def rounded_table(df: pd.DataFrame) -> pd.DataFrame:
    """A selector table as written: rounded to 6 decimals, McNemar counts as integers (empty
    where absent), p-values unrounded (6 significant digits in the CSV)."""
    for col in ("mcnemar_b", "mcnemar_c"):
        if col in df:
            df[col] = df[col].astype("Int64")
    rounded = df.round(_DECIMALS)
    if "mcnemar_p" in df:
        rounded["mcnemar_p"] = df["mcnemar_p"]
    return rounded


def online_time_rows(cell_key: tuple, learned_seconds: Mapping[str, float],
                     seconds_per_candidate: float, shape: tuple, hybrid_base: str | None,
                     hybrid_k: Sequence[int]) -> list[dict]:
    """Online time of every selector on the cell ``cell_key`` = ``(setting, N, N_fixed)`` of
    ``shape`` = ``(n_runs, n_candidates)`` (module docstring), with how it was obtained (s)."""
    (setting, n, n_fixed), (n_runs, n_candidates) = cell_key, shape
    rows = [{"setting": setting, "selector": name, "n_vehicles": n, "n_fixed": n_fixed,
             "online_time_s": float(t), "how": "measured"} for name, t in learned_seconds.items()]
    rows.append({"setting": setting, "selector": "random", "n_vehicles": n, "n_fixed": n_fixed,
                 "online_time_s": 0.0, "how": "none"})
    rows.append({"setting": setting, "selector": "rollout", "n_vehicles": n, "n_fixed": n_fixed,
                 "online_time_s": n_runs * n_candidates * seconds_per_candidate,
                 "how": "estimated: R x L x measured simulation time per candidate"})
    if hybrid_base in learned_seconds:
        for k in hybrid_k:
            rows.append({"setting": setting, "selector": f"hybrid_{int(k)}", "n_vehicles": n,
                         "n_fixed": n_fixed,
                         "online_time_s": learned_seconds[hybrid_base]
                         + n_runs * min(int(k), n_candidates) * seconds_per_candidate,
                         "how": f"estimated: {hybrid_base} measured + R x k x measured "
                                "simulation time per candidate"})
    return rows


# --------------------------------------------------------------------------------------------
# one setting
# --------------------------------------------------------------------------------------------
def simulation_seconds_per_candidate(cell, grid, sim_params, timing_runs: int) -> float:
    """Measured wall time (s) to simulate one candidate of this cell with one thread: the mean
    over the candidates of the cell's first ``timing_runs`` runs, after one untimed warm-up
    simulation (numba compilation is no online cost)."""
    cand = np.asarray(cell["candidates"], dtype=float)
    goals = np.asarray(cell["goals"], dtype=float)
    runs = int(min(max(timing_runs, 1), cand.shape[0]))
    n_cand, n = cand.shape[1], cand.shape[2]
    rep = np.ascontiguousarray(np.broadcast_to(goals[:runs, None], (runs, n_cand, n, 2))
                               .reshape(-1, n, 2))
    flat = np.ascontiguousarray(cand[:runs].reshape(-1, n, 3))
    seeds = np.arange(len(flat))  # timing only: under a disturbance any seeds cost the same
    simulate(flat[:1], rep[:1], grid, sim_params, threads=1, run_seeds=seeds[:1])
    started = time.perf_counter()
    simulate(flat, rep, grid, sim_params, threads=1, run_seeds=seeds)
    return (time.perf_counter() - started) / flat.shape[0]


def cell_scores(selectors: Mapping, cell: Mapping[str, np.ndarray]) -> tuple[dict, dict]:
    """``({name: scores[R, L]}, {name: online seconds})`` of every fitted selector on one cell
    (:func:`safeinit.selection.selectors.timed_choice`)."""
    scores, seconds = {}, {}
    for name, selector in selectors.items():
        _, scores[name], seconds[name] = timed_choice(selector, cell["candidates"], cell["goals"],
                                                      cell["fixed_mask"])
    return scores, seconds


def score_setting(setting, cell_paths, selectors, grid, sim_params, selectors_config,
                  confidence, progress=None):
    """Score every selector on every stored cell of one setting.

    ``cell_paths``: ``{(n, n_fixed): path}``; ``selectors``: ``{n: {name: selector}}`` (fitted,
    ``safeinit.selection.selectors``). Returns ``(table, timing)``: :func:`selectors_table` and the online
    times (:func:`online_time_rows`)."""
    hybrid_base, hybrid_k = selectors_config["hybrid_base"], selectors_config["hybrid_k"]
    rows, times = [], []
    for (n, n_fixed), path in sorted(cell_paths.items()):
        cell = read_cell(path)
        scores, seconds = cell_scores(selectors[n], cell)
        choices = cell_choices(cell, scores, hybrid_base, hybrid_k)
        rows += selector_rows(setting, n, n_fixed, cell, choices, confidence)
        per_candidate = simulation_seconds_per_candidate(cell, grid, sim_params,
                                                         selectors_config["timing_runs"])
        times += online_time_rows((setting, n, n_fixed), seconds, per_candidate,
                                  cell["success"].shape, hybrid_base, hybrid_k)
        if progress is not None:
            progress(f"{setting} N={n} N_fixed={n_fixed}: " + ", ".join(
                f"{r['selector']} {r['p_s']:.1f}" for r in rows[-len(choices):]))
    return selectors_table(rows, confidence), pd.DataFrame(times)


# --------------------------------------------------------------------------------------------
# the README's table
# --------------------------------------------------------------------------------------------
def readme_table(tables: Sequence[pd.DataFrame], timings: Sequence[pd.DataFrame]) -> str:
    """Markdown table of the pooled rows: per selector, per setting ``p_s`` and mean share of the
    gap closed, the mean share over every cell of every setting, the pooled McNemar p against
    paper_mlp (all cells of all settings) and the mean online time per cell (ms)."""
    df = pd.concat(tables, ignore_index=True)
    timing = pd.concat(timings, ignore_index=True)
    cells = df[df["n_vehicles"].astype(str) != "all"]
    pooled = df[df["n_vehicles"].astype(str) == "all"]
    settings = list(dict.fromkeys(df["setting"]))
    head = ["selector"] + [f"{s} p_s (%)" for s in settings] + [f"{s} gap closed" for s in settings]
    head += ["gap closed, all cells", "McNemar p vs paper_mlp", "online ms per cell"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name in dict.fromkeys(df["selector"]):
        mine = cells[cells["selector"] == name]
        row = [name]
        for s in settings:
            p = pooled[(pooled["selector"] == name) & (pooled["setting"] == s)]
            row.append(f"{float(p['p_s'].iloc[0]):.1f}" if len(p) else "-")
        for s in settings:
            p = pooled[(pooled["selector"] == name) & (pooled["setting"] == s)]
            row.append(f"{float(p['gap_closed'].iloc[0]):.2f}" if len(p) else "-")
        row.append(f"{np.nanmean(mine['gap_closed'].to_numpy(dtype=float)):.2f}")
        if "mcnemar_b" in mine and mine["mcnemar_b"].notna().all():
            b, c = int(mine["mcnemar_b"].sum()), int(mine["mcnemar_c"].sum())
            p = mcnemar_exact(b, c)
            row.append("-" if name == REFERENCE_SELECTOR else
                       ("< 1e-300" if p < 1e-300 else f"{p:.2g}"))
        else:
            row.append("-")
        t = timing[timing["selector"] == name]
        how = " (est.)" if len(t) and t["how"].iloc[0].startswith("estimated") else ""
        row.append(f"{1000.0 * t['online_time_s'].mean():.1f}{how}" if len(t) else "-")
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="safeinit selectors", formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        description="Print the README's pooled selector table from tables/<setting>_selectors.csv")
    parser.add_argument("tables_dir", nargs="?", default="results/tables",
                        help="the folder of <setting>_selectors.csv")
    parser.add_argument("--settings", nargs="+", default=["v6_r4", "v5_r5"],
                        help="the settings to pool")
    args = parser.parse_args(argv)
    base = Path(args.tables_dir)
    tables, timings = [], []
    for s in args.settings:
        table = base / f"{s}_selectors.csv"
        timing = base / f"{s}_selectors_online_timing.csv"
        for path in (table, timing):
            if not path.exists():
                print(f"{path}: not found (run snakemake {path})", file=sys.stderr)
                return 1
        tables.append(pd.read_csv(table, dtype={"n_vehicles": str, "n_fixed": str}))
        timings.append(pd.read_csv(timing))
    print(readme_table(tables, timings))
    return 0


if __name__ == "__main__":
    sys.exit(main())
