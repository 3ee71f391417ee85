"""The L sweep (safeinit.studies.candidate_sweep): prefixes, per-run random choice, metrics, figure."""

import numpy as np
import pandas as pd
import pytest

from safeinit.studies.candidate_sweep import check_sizes, plot_sweep, random_choices, sweep_metrics

SIZES = [1, 2, 5, 10]


def outcomes(rng, runs=300, largest=10):
    success = rng.random((runs, largest)) < 0.6
    violations = np.where(success, 0, rng.integers(1, 4, (runs, largest)))
    # a useful score: successful candidates score higher on average
    probabilities = np.clip(0.5 + 0.3 * (success - 0.5) + rng.normal(0, 0.2, success.shape), 0, 1)
    return success, violations, probabilities


def test_random_choice_is_per_run_and_in_range():
    choice = random_choices(3, "v6_r4", 4, 1, 200, [10, 1, 5, 2])
    assert choice.shape == (200, 4)
    assert np.all(choice[:, 0] == 0)  # L = 1 (sizes are sorted)
    assert np.all(choice < np.array([1, 2, 5, 10]))
    np.testing.assert_array_equal(random_choices(3, "v6_r4", 4, 1, 50, SIZES), choice[:50])
    assert not np.array_equal(random_choices(3, "v6_r4", 4, 2, 50, SIZES), choice[:50])
    assert len(np.unique(choice[:, 3])) == 10


def test_sweep_metrics_on_prefixes():
    rng = np.random.default_rng(5)
    success, violations, probabilities = outcomes(rng)
    choice = random_choices(3, "v6_r4", 4, 0, len(success), SIZES)
    rows = pd.DataFrame(sweep_metrics(success, violations, probabilities, choice, SIZES, 0.95))
    p = rows.pivot(index="L", columns="strategy", values="p_s")
    # L = 1: every strategy takes the first candidate
    assert p.loc[1].nunique() == 1
    assert p.loc[1, "learned"] == pytest.approx(100 * success[:, 0].mean())
    # the oracle never loses, grows with L, and is the any-success rate of the prefix
    for size in SIZES:
        assert p.loc[size, "oracle"] == pytest.approx(100 * success[:, :size].any(axis=1).mean())
        assert p.loc[size, "oracle"] >= max(p.loc[size, "learned"], p.loc[size, "random"])
        assert p.loc[size, "expected_random"] == pytest.approx(100 * success[:, :size].mean())
    assert p["oracle"].is_monotonic_increasing
    assert p.loc[10, "learned"] > p.loc[10, "expected_random"] + 5  # the score is informative
    learned = rows[rows["strategy"] == "learned"]
    assert (learned["p_s_low"] <= learned["p_s"]).all() and (learned["p_s"] <= learned["p_s_high"]).all()
    with pytest.raises(ValueError, match="exceeds"):
        sweep_metrics(success, violations, probabilities, choice, [1, 20], 0.95)


def test_sizes_are_checked():
    assert check_sizes([5, 1, 5]) == [1, 5]
    with pytest.raises(ValueError, match="l_sweep.sizes"):
        check_sizes([0, 2])


@pytest.mark.slow  # matplotlib's import and first figure: several seconds on the shared machine
def test_figure_is_written(tmp_path):
    rng = np.random.default_rng(6)
    rows = []
    for n in (3, 4):
        for f in range(2):
            success, violations, probabilities = outcomes(rng, 50)
            choice = random_choices(1, "s", n, f, 50, SIZES)
            rows += [{"n_vehicles": n, "n_fixed": f, **r} for r in
                     sweep_metrics(success, violations, probabilities, choice, SIZES, 0.95)]
    path = tmp_path / "l_sweep.png"
    plot_sweep(pd.DataFrame(rows), path, title="test")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
