"""Evaluation of the initialisation strategies: metrics, intervals, paired test and tables.

One *cell* is one ``(setting, N, N_fixed)`` combination (``docs/method.md``, "Evaluation"). Its raw outcome is
two arrays over ``R`` runs and ``L`` candidate start sets per run, filled by simulating *every*
candidate with the same controller:

- ``success[R, L]`` (bool): every vehicle arrived and there was no safety violation;
- ``violations[R, L]`` (int >= 0): number of (pair, time step) danger-zone violations;

plus the two paired choices ``learned_choice[R]`` (:func:`choose_learned`, argmax of the model's
predicted success probability, ties to the lowest index) and ``random_choice[R]`` (a uniform draw
from a numpy Generator, :func:`choose_random`). Simulating all ``L`` candidates lets us report, on
the very same runs, two reference strategies beside the learned and random ones:

- ``expected_random``: the exact expectation of the random strategy given the run, i.e. the mean
  over the ``L`` candidates of each run (success fraction, mean violations), then averaged over runs.
  It removes the noise of the single random draw.
- ``oracle``: the best candidate in hindsight (:func:`oracle_choice`): a successful candidate if the
  run has one, otherwise the candidate with the fewest violations; ties go to the lowest index. Its
  success and violations are those of that pick (a successful candidate has 0 violations by
  definition, so oracle violations are the minimum over candidates whenever one succeeds, and the
  minimum over candidates otherwise too).

Metrics (paper, Experiments section):

- ``p_s`` = percent of runs that succeed (:func:`success_rate`);
- ``N_col`` = total violations over all runs / (N x N_runs) (:func:`n_col`), the paper's text
  definition, kept under that name in the long table (``*_cells.csv``);
- ``violations_per_run`` = total violations / N_runs: the unit of the paper's *tables* (its
  printed ``N_col`` numbers match a per-run count, e.g. 1.575 ours vs 1.58 theirs at v6_r4,
  N = 4, N_fixed = 0), so every table that compares with the paper (the paper layout, the
  comparison) shows this one, in columns named ``..._N_col_per_run``;
- ``timeout_runs``: runs that end with some vehicle still flying at ``t_max`` (when the
  simulator's timeout flags are passed to :func:`cell_metrics`);
- ``gap_closed``: the share of the expected-random -> oracle gap in ``p_s`` that the learned
  choice closes (:func:`gap_closed`).

Intervals at the configured confidence (two-sided):

- ``p_s`` of learned / random / oracle: Wilson score interval on ``k`` successes of ``R`` runs;
- ``p_s`` of expected_random: percentile bootstrap over runs of the per-run success fractions;
- ``N_col`` and ``violations_per_run`` of every strategy, and the paired difference of violations
  per run (learned - random): percentile bootstrap over runs.

All bootstrap intervals of one cell share one matrix of resampled run indices,
``rng.integers(0, R, size=(n_bootstrap, R))``, drawn once from the Generator passed to
:func:`cell_metrics` (it is the only draw from that Generator), so a cell's intervals are a
deterministic function of that Generator's state and :func:`bootstrap_interval` with an
identically seeded Generator reproduces any of them.

Paired test on success, learned vs random: exact McNemar (:func:`mcnemar_exact`) on the discordant
runs ``b`` (learned succeeded, random failed) and ``c`` (random succeeded, learned failed).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from .io import atomic_path

__all__ = [
    "STRATEGIES",
    "PAPER_TABLES_PATH",
    "choose_learned",
    "choose_random",
    "oracle_choice",
    "success_rate",
    "n_col",
    "violations_per_run",
    "gap_closed",
    "wilson_interval",
    "bootstrap_interval",
    "mcnemar_exact",
    "cell_metrics",
    "long_table",
    "paper_layout_table",
    "paper_layout_columns",
    "load_paper_tables",
    "comparison_table",
    "write_csv_atomic",
]

#: Strategies reported by :func:`cell_metrics`, in key-prefix form (``learned_p_s`` ...).
STRATEGIES = ("learned", "random", "expected_random", "oracle")

#: The transcription of the paper's Tables I (v6_r4) and II (v5_r5).
PAPER_TABLES_PATH = Path(__file__).resolve().parent / "data" / "paper_tables.csv"

_CELL_KEYS = ("setting", "n_vehicles", "n_fixed")
_PAPER_COLUMNS = ("setting", "n_vehicles", "n_fixed", "strategy", "p_s", "N_col")
_DASH = "-"


# --------------------------------------------------------------------------------------------
# choices
# --------------------------------------------------------------------------------------------
def choose_learned(probabilities) -> np.ndarray:
    """Index of the candidate with the highest predicted success probability, per run.

    ``probabilities[R, L]``; ties go to the lowest index (``numpy.argmax`` semantics). NaN
    probabilities are rejected (argmax would silently pick them).
    """
    p = np.asarray(probabilities, dtype=float)
    if p.ndim != 2 or p.shape[1] == 0:
        raise ValueError(f"probabilities must have shape [R, L] with L >= 1, got {p.shape}")
    if np.isnan(p).any():
        raise ValueError("probabilities contain NaN")
    return np.argmax(p, axis=1).astype(np.int64)


def choose_random(n_runs: int, n_candidates: int, rng: np.random.Generator) -> np.ndarray:
    """Uniform random candidate index per run: ``rng.integers(0, n_candidates, size=n_runs)``."""
    if n_candidates < 1 or n_runs < 0:
        raise ValueError("need n_candidates >= 1 and n_runs >= 0")
    return rng.integers(0, n_candidates, size=n_runs).astype(np.int64)


def oracle_choice(success, violations) -> np.ndarray:
    """Best candidate in hindsight, per run.

    A successful candidate if the run has any (the successful one with the fewest violations,
    which is 0 for a consistent success), otherwise the candidate with the fewest violations;
    ties go to the lowest index.
    """
    s, v = _check_outcomes(success, violations)
    any_success = s.any(axis=1, keepdims=True)
    eligible = s | ~any_success
    score = np.where(eligible, v.astype(float), np.inf)
    return np.argmin(score, axis=1).astype(np.int64)


# --------------------------------------------------------------------------------------------
# metrics
# --------------------------------------------------------------------------------------------
def success_rate(success) -> float:
    """``p_s`` in percent: 100 x mean of the per-run success (bool or fraction) array."""
    s = np.asarray(success, dtype=float)
    if s.size == 0:
        raise ValueError("success is empty")
    return float(100.0 * s.mean())


def n_col(violations, n_vehicles: int) -> float:
    """The paper's ``N_col``: total violations over all runs / (N x N_runs).

    ``violations`` is the per-run array (one chosen candidate per run, or per-run means).
    """
    v = np.asarray(violations, dtype=float)
    if v.size == 0:
        raise ValueError("violations is empty")
    if n_vehicles < 1:
        raise ValueError("n_vehicles must be >= 1")
    return float(v.sum() / (n_vehicles * v.size))


def violations_per_run(violations) -> float:
    """Total violations / N_runs: the unit of the paper's printed ``N_col`` numbers."""
    v = np.asarray(violations, dtype=float)
    if v.size == 0:
        raise ValueError("violations is empty")
    return float(v.mean())


def gap_closed(learned_p_s: float, expected_random_p_s: float, oracle_p_s: float) -> float:
    """Share of the expected-random -> oracle gap in ``p_s`` that the learned choice closes:
    ``(learned - expected_random) / (oracle - expected_random)`` (a fraction; 1 = as good as the
    oracle, 0 = no better than random choice, negative = worse).

    NaN-safe: when the gap ``oracle - expected_random`` is 0 (every candidate of every run has the
    same outcome, so no choice can help) the share is undefined and NaN is returned, never an
    error or an infinity. (The oracle picks a successful candidate whenever a run has one, so the
    gap is never negative.)
    """
    gap = float(oracle_p_s) - float(expected_random_p_s)
    if gap == 0.0 or not np.isfinite(gap):
        return float("nan")
    return float((float(learned_p_s) - float(expected_random_p_s)) / gap)


# --------------------------------------------------------------------------------------------
# intervals and tests
# --------------------------------------------------------------------------------------------
def _z(confidence: float) -> float:
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    from scipy import stats  # imported here: the table rules need no scipy (start-up)

    return float(stats.norm.ppf(0.5 + confidence / 2.0))


def wilson_interval(k: int, n: int, confidence: float) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion, as fractions in [0, 1].

    ``centre = (p + z^2/2n) / (1 + z^2/n)``,
    ``half = z / (1 + z^2/n) * sqrt(p (1 - p) / n + z^2 / 4n^2)``, ``p = k / n``,
    ``z`` the two-sided normal quantile. The ends are exactly 0 for ``k = 0`` and 1 for ``k = n``.
    """
    if n < 1:
        raise ValueError("wilson_interval needs n >= 1")
    if not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    z = _z(confidence)
    p = k / n
    z2n = z * z / n
    centre = (p + z2n / 2.0) / (1.0 + z2n)
    half = z / (1.0 + z2n) * np.sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n))
    low = 0.0 if k == 0 else max(0.0, centre - half)
    high = 1.0 if k == n else min(1.0, centre + half)
    return float(low), float(high)


def _bootstrap_indices(n: int, n_bootstrap: int, rng: np.random.Generator) -> np.ndarray:
    if n < 1:
        raise ValueError("bootstrap needs at least one value")
    if n_bootstrap < 1:
        raise ValueError("n_bootstrap must be >= 1")
    return rng.integers(0, n, size=(n_bootstrap, n))


def _percentile(boot_stats: np.ndarray, confidence: float) -> tuple[float, float]:
    _z(confidence)  # validates confidence
    alpha = 1.0 - confidence
    low, high = np.quantile(boot_stats, [alpha / 2.0, 1.0 - alpha / 2.0])
    return float(low), float(high)


def _apply_statistic(statistic: Callable, samples: np.ndarray) -> np.ndarray:
    try:
        out = np.asarray(statistic(samples, axis=1), dtype=float)
        if out.shape == (samples.shape[0],):
            return out
    except TypeError:
        pass
    return np.array([statistic(row) for row in samples], dtype=float)


def bootstrap_interval(values, n_bootstrap: int, confidence: float, rng: np.random.Generator,
                       statistic: Callable = np.mean) -> tuple[float, float]:
    """Percentile bootstrap interval of ``statistic`` over the 1-D array ``values`` (runs).

    Draws ``rng.integers(0, len(values), size=(n_bootstrap, len(values)))`` resample indices
    (exactly the draw :func:`cell_metrics` makes), applies ``statistic`` to each resample
    (``statistic(samples, axis=1)`` if it supports it, else row by row) and returns the
    ``(1 - confidence)/2`` and ``(1 + confidence)/2`` quantiles (numpy's linear method).
    """
    x = np.asarray(values, dtype=float)
    if x.ndim != 1:
        raise ValueError("bootstrap_interval expects a 1-D array of per-run values")
    idx = _bootstrap_indices(x.size, n_bootstrap, rng)
    return _percentile(_apply_statistic(statistic, x[idx]), confidence)


def mcnemar_exact(b: int, c: int) -> float:
    """Exact two-sided McNemar p-value from the discordant counts ``b`` and ``c``.

    ``p = min(1, 2 * BinomCDF(min(b, c); b + c, 1/2))``, and ``p = 1`` when ``b + c = 0``.
    """
    b, c = int(b), int(c)
    if b < 0 or c < 0:
        raise ValueError("discordant counts must be >= 0")
    n = b + c
    if n == 0:
        return 1.0
    from scipy import stats

    return float(min(1.0, 2.0 * stats.binom.cdf(min(b, c), n, 0.5)))


# --------------------------------------------------------------------------------------------
# one cell
# --------------------------------------------------------------------------------------------
def _check_outcomes(success, violations) -> tuple[np.ndarray, np.ndarray]:
    s = np.asarray(success)
    v = np.asarray(violations)
    if s.ndim != 2 or s.shape[0] < 1 or s.shape[1] < 1:
        raise ValueError(f"success must have shape [R, L] with R, L >= 1, got {s.shape}")
    if v.shape != s.shape:
        raise ValueError(f"violations shape {v.shape} != success shape {s.shape}")
    if s.dtype != bool:
        if not np.isin(s, (0, 1)).all():
            raise ValueError("success must be boolean")
        s = s.astype(bool)
    if not np.issubdtype(v.dtype, np.integer):
        if not np.all(np.isfinite(v)) or not np.all(v == np.round(v)):
            raise ValueError("violations must be integer counts")
        v = v.astype(np.int64)
    if (v < 0).any():
        raise ValueError("violations must be >= 0")
    if (s & (v > 0)).any():
        raise ValueError("a run with violations cannot be a success (success = all arrived, no "
                         "violation)")
    return s, v.astype(np.int64)


def _check_choice(choice, n_runs: int, n_candidates: int, name: str) -> np.ndarray:
    ch = np.asarray(choice)
    if ch.shape != (n_runs,) or not np.issubdtype(ch.dtype, np.integer):
        raise ValueError(f"{name} must be an integer array of shape ({n_runs},), got "
                         f"{ch.dtype}{ch.shape}")
    if ((ch < 0) | (ch >= n_candidates)).any():
        raise ValueError(f"{name} has an index outside [0, {n_candidates})")
    return ch.astype(np.int64)


def cell_metrics(success, violations, learned_choice, random_choice, n_vehicles: int,
                 confidence: float, n_bootstrap: int, rng: np.random.Generator,
                 timeout=None) -> dict:
    """All metrics of one cell as a flat dict of plain Python ints and floats.

    Keys, for each strategy ``s`` in :data:`STRATEGIES` (learned, random, expected_random,
    oracle):

    - ``s_n_success``: number of successful runs (a float, the expected count, for
      expected_random);
    - ``s_p_s``, ``s_p_s_low``, ``s_p_s_high``: success rate in percent and its interval (Wilson
      for learned / random / oracle, percentile bootstrap of per-run success fractions for
      expected_random);
    - ``s_N_col``, ``s_N_col_low``, ``s_N_col_high``: the paper's N_col and its bootstrap interval;
    - ``s_violations_per_run``, ``..._low``, ``..._high``: violations per run (= N x N_col, the
      unit of the paper's tables) and its bootstrap interval;
    - ``s_timeout_runs`` (only when ``timeout[R, L]``, the simulator's per-candidate flag "some
      vehicle still flying at t_max", is given): runs of that strategy's pick that timed out (the
      expected count, a float, for expected_random).

    ``gap_closed``: :func:`gap_closed` of the learned, expected-random and oracle ``p_s`` (NaN
    when the oracle is no better than expected random).

    Paired learned vs random (same runs):

    - ``mcnemar_b`` (learned succeeded, random failed), ``mcnemar_c`` (random succeeded,
      learned failed), ``mcnemar_p`` (exact two-sided);
    - ``diff_p_s`` = learned_p_s - random_p_s (percentage points);
    - ``diff_N_col``, ``diff_violations_per_run`` (learned - random, negative = learned better)
      with ``diff_violations_per_run_low`` / ``_high`` (bootstrap of the per-run differences);
    - ``same_choice_runs``: runs where both strategies picked the same candidate.

    Bookkeeping: ``n_runs``, ``n_candidates``, ``confidence``, ``n_bootstrap``.

    ``rng`` is used once, for the shared bootstrap index matrix (see the module docstring).
    """
    s, v = _check_outcomes(success, violations)
    n_runs, n_candidates = s.shape
    if timeout is not None:
        t = np.asarray(timeout)
        if t.shape != s.shape or t.dtype != bool:
            raise ValueError(f"timeout must be a bool array of shape {s.shape}, got "
                             f"{t.dtype}{t.shape}")
    lc = _check_choice(learned_choice, n_runs, n_candidates, "learned_choice")
    rc = _check_choice(random_choice, n_runs, n_candidates, "random_choice")
    if int(n_vehicles) < 1:
        raise ValueError("n_vehicles must be >= 1")
    n_vehicles = int(n_vehicles)
    _z(confidence)

    rows = np.arange(n_runs)
    oc = oracle_choice(s, v)
    per_run = {  # strategy -> (per-run success in [0, 1], per-run violations)
        "learned": (s[rows, lc].astype(float), v[rows, lc].astype(float)),
        "random": (s[rows, rc].astype(float), v[rows, rc].astype(float)),
        "expected_random": (s.mean(axis=1), v.mean(axis=1)),
        "oracle": (s[rows, oc].astype(float), v[rows, oc].astype(float)),
    }

    idx = _bootstrap_indices(n_runs, n_bootstrap, rng)

    def boot(x: np.ndarray) -> tuple[float, float]:
        return _percentile(x[idx].mean(axis=1), confidence)

    out: dict = {
        "n_runs": int(n_runs),
        "n_candidates": int(n_candidates),
        "confidence": float(confidence),
        "n_bootstrap": int(n_bootstrap),
    }
    for name in STRATEGIES:
        succ, viol = per_run[name]
        if name == "expected_random":
            out[f"{name}_n_success"] = float(succ.sum())
            low, high = boot(succ)
        else:
            k = int(round(succ.sum()))
            out[f"{name}_n_success"] = k
            low, high = wilson_interval(k, n_runs, confidence)
        out[f"{name}_p_s"] = success_rate(succ)
        out[f"{name}_p_s_low"] = 100.0 * low
        out[f"{name}_p_s_high"] = 100.0 * high
        vlow, vhigh = boot(viol)
        out[f"{name}_N_col"] = n_col(viol, n_vehicles)
        out[f"{name}_N_col_low"] = vlow / n_vehicles
        out[f"{name}_N_col_high"] = vhigh / n_vehicles
        out[f"{name}_violations_per_run"] = violations_per_run(viol)
        out[f"{name}_violations_per_run_low"] = vlow
        out[f"{name}_violations_per_run_high"] = vhigh
    if timeout is not None:
        picks = {"learned": lc, "random": rc, "oracle": oc}
        for name in STRATEGIES:
            if name == "expected_random":
                out[f"{name}_timeout_runs"] = float(t.mean(axis=1).sum())
            else:
                out[f"{name}_timeout_runs"] = int(np.count_nonzero(t[rows, picks[name]]))
    out["gap_closed"] = gap_closed(out["learned_p_s"], out["expected_random_p_s"],
                                   out["oracle_p_s"])

    ls, rs = per_run["learned"][0].astype(bool), per_run["random"][0].astype(bool)
    b = int(np.count_nonzero(ls & ~rs))
    c = int(np.count_nonzero(rs & ~ls))
    out["mcnemar_b"] = b
    out["mcnemar_c"] = c
    out["mcnemar_p"] = mcnemar_exact(b, c)
    out["diff_p_s"] = out["learned_p_s"] - out["random_p_s"]
    dv = per_run["learned"][1] - per_run["random"][1]
    out["diff_N_col"] = out["learned_N_col"] - out["random_N_col"]
    out["diff_violations_per_run"] = float(dv.mean())
    dlow, dhigh = boot(dv)
    out["diff_violations_per_run_low"] = dlow
    out["diff_violations_per_run_high"] = dhigh
    out["same_choice_runs"] = int(np.count_nonzero(lc == rc))
    return out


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
    """Write ``df`` (no index) to ``path`` atomically (:func:`safeinit.io.atomic_path`). Floats
    use ``float_format`` and lines end with ``\\n``, so identical frames give byte-identical
    files. Returns the path."""
    path = Path(path)
    with atomic_path(path, suffix=".csv") as tmp:
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            df.to_csv(fh, index=False, float_format=float_format, lineterminator="\n")
    return path
