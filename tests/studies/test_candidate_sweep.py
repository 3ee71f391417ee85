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


def _sweep_table():
    """p_s per (N, N_fixed, strategy, L) in shuffled row order: N = 3 with N_fixed 0, 1 and N = 4
    with N_fixed 0 to 3; the value encodes its key."""
    strategies = ("random", "learned", "oracle", "expected_random")
    rows = [{"n_vehicles": n, "n_fixed": f, "strategy": s, "L": size,
             "p_s": 10.0 * k + f + size / 10 + n / 100}
            for n in (3, 4) for f in range(n) if (n, f) != (3, 2)
            for k, s in enumerate(strategies) for size in (4, 1, 2)]
    return pd.DataFrame(rows).sample(frac=1.0, random_state=0)


def test_figure_shows_p_s_against_l_per_n_and_strategy(tmp_path, saved_figures):
    import matplotlib.colors as mcolors

    from _figures import is_png, legend_labels, only

    table = _sweep_table()
    path = tmp_path / "l_sweep.png"
    plot_sweep(table, path, title="test")
    fig = only(saved_figures)
    assert is_png(path)
    assert fig.get_suptitle() == "test"
    assert len(fig.axes) == 2  # one panel per N
    assert [ax.get_title() for ax in fig.axes] == ["N = 3 (thick: N_fixed = 0)",
                                                   "N = 4 (thick: N_fixed = 0)"]
    assert [ax.get_ylabel() for ax in fig.axes] == ["p_s (%)", ""]
    colours = {"random": "tab:orange", "learned": "tab:blue", "oracle": "tab:green",
               "expected_random": "tab:grey"}
    for ax, n, n_fixed in zip(fig.axes, (3, 4), ((0, 1), (0, 1, 2, 3))):
        assert ax.get_xscale() == "log" and ax.get_xlabel() == "candidates L"
        assert list(ax.get_xticks()) == [1, 2, 4]
        lines = ax.get_lines()
        assert len(lines) == len(colours) * len(n_fixed)  # one per strategy and N_fixed
        thick = [line for line in lines if line.get_linewidth() == 2.0]
        assert len(thick) == len(colours)
        assert all(line.get_marker() == "o" for line in thick)
        # lines in order: strategy, then N_fixed; each sorted by L, in the strategy's colour
        for i, (k, f) in enumerate((k, f) for k in range(4) for f in n_fixed):
            colour = list(colours.values())[k]
            assert mcolors.to_rgb(lines[i].get_color()) == mcolors.to_rgb(colour)
            np.testing.assert_array_equal(lines[i].get_xdata(), [1, 2, 4])
            np.testing.assert_allclose(lines[i].get_ydata(),
                                       10.0 * k + f + np.array([1, 2, 4]) / 10 + n / 100)
            assert lines[i].get_linewidth() == (2.0 if f == 0 else 0.8)
    assert fig.axes[0].get_legend() is None
    assert legend_labels(fig.axes[1].get_legend()) == ["random", "learned", "oracle",
                                                       "expected random"]
