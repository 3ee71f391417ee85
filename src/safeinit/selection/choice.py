"""The choice rules among ``L`` candidate start sets of a run: the learned choice (the highest
predicted success, ties to the lowest index), a uniform random choice, and the oracle's (the best
candidate in hindsight). ``docs/method.md``, "Evaluation"."""

from __future__ import annotations

import numpy as np

__all__ = ["choose_learned", "choose_random", "oracle_choice", "check_outcomes"]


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
    s, v = check_outcomes(success, violations)
    any_success = s.any(axis=1, keepdims=True)
    eligible = s | ~any_success
    score = np.where(eligible, v.astype(float), np.inf)
    return np.argmin(score, axis=1).astype(np.int64)


def check_outcomes(success, violations) -> tuple[np.ndarray, np.ndarray]:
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
