"""Evaluation of the initialisation strategies: metrics, intervals and the paired test.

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

from dataclasses import dataclass
from typing import Callable

import numpy as np

from safeinit.selection.choice import check_outcomes, oracle_choice

__all__ = [
    "STRATEGIES",
    "success_rate",
    "n_col",
    "violations_per_run",
    "gap_closed",
    "wilson_interval",
    "bootstrap_interval",
    "mcnemar_exact",
    "Intervals",
    "cell_metrics",
]

#: Strategies reported by :func:`cell_metrics`, in key-prefix form (``learned_p_s`` ...).
STRATEGIES = ("learned", "random", "expected_random", "oracle")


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
def _check_choice(choice, n_runs: int, n_candidates: int, name: str) -> np.ndarray:
    ch = np.asarray(choice)
    if ch.shape != (n_runs,) or not np.issubdtype(ch.dtype, np.integer):
        raise ValueError(f"{name} must be an integer array of shape ({n_runs},), got "
                         f"{ch.dtype}{ch.shape}")
    if ((ch < 0) | (ch >= n_candidates)).any():
        raise ValueError(f"{name} has an index outside [0, {n_candidates})")
    return ch.astype(np.int64)


@dataclass(frozen=True)
class Intervals:
    """How :func:`cell_metrics` computes its intervals: ``confidence``, the two-sided level in
    (0, 1) (e.g. 0.95); ``n_bootstrap``, the number of bootstrap resamples; ``rng``, the
    generator drawn once for the shared bootstrap index matrix (see the module docstring)."""

    confidence: float
    n_bootstrap: int
    rng: np.random.Generator


def cell_metrics(success, violations, learned_choice, random_choice, n_vehicles: int,
                 intervals: Intervals, *, timeout=None) -> dict:
    """All metrics of one cell as a flat dict of plain Python ints and floats.

    ``success[R, L]``, ``violations[R, L]``: every candidate's outcome; ``learned_choice[R]``,
    ``random_choice[R]``: the paired picks; ``n_vehicles``: N; ``intervals``: the confidence
    level, the bootstrap resamples and their generator (:class:`Intervals`).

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

    ``intervals.rng`` is used once, for the shared bootstrap index matrix (see the module
    docstring).
    """
    confidence, n_bootstrap, rng = intervals.confidence, intervals.n_bootstrap, intervals.rng
    s, v = check_outcomes(success, violations)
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
