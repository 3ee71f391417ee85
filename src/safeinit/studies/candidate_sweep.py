"""The L sweep: how success grows with the number of candidates for random, learned and oracle.

One cell (setting, N, N_fixed) draws its runs with :func:`safeinit.evaluation.cells.draw_cell` for the
largest ``L`` of ``l_sweep.sizes`` only, scores every candidate with the evaluation model and
simulates every candidate once. A smaller ``L`` uses the first ``L`` candidates of each run (a
prefix), so every L is evaluated on the same runs and the same simulations: the curves are
paired. Per L and run:

* learned: the candidate of highest predicted probability among the first L (ties: lowest index);
* random: ``rng.integers(L)`` from the run's generator keyed
  ``(seed, STAGE_L_SWEEP, setting, N, run, N_fixed)``: one draw ``integers(L)`` per listed L,
  in increasing order of L (the sizes are sorted first);
* oracle: the best of the first L in hindsight (:func:`safeinit.evaluation.oracle_choice`);
* expected random: the mean success of the first L (the exact expectation of random choice).

``p_s`` in percent with Wilson intervals; violations per run. (``draw_cell``'s own random choice,
a draw over the largest L, is not used.)
"""

from __future__ import annotations

import numpy as np

from safeinit.selection.choice import choose_learned
from safeinit.evaluation.statistics import oracle_choice, success_rate, wilson_interval
from safeinit.features.paper_map import DEFAULT_REFERENCE
from safeinit.evaluation.cells import Cell, score_candidates
from safeinit.core.seeding import STAGE_L_SWEEP, run_generator
from safeinit.core.specs import CandidateSweepSpec
from safeinit.core.io import atomic_path

STRATEGIES = ("random", "learned", "oracle")
COLUMNS = ("setting", "n_vehicles", "n_fixed", "L", "strategy", "p_s", "p_s_low", "p_s_high",
           "violations_per_run")


def check_sizes(sizes) -> list[int]:
    """Sorted, unique candidate counts (each >= 1)."""
    sizes = sorted({int(s) for s in sizes})
    if not sizes or sizes[0] < 1:
        raise ValueError(f"l_sweep.sizes must be one or more integers >= 1, got {sizes!r}")
    return sizes


def random_choices(seed, setting, n, n_fixed, n_runs, sizes) -> np.ndarray:
    """``[R, len(sizes)]``: the random choice of every run for every L (module docstring)."""
    sizes = check_sizes(sizes)
    choice = np.empty((n_runs, len(sizes)), dtype=np.int64)
    for r in range(n_runs):
        rng = run_generator(seed, STAGE_L_SWEEP, setting, n, r, n_fixed)
        for k, size in enumerate(sizes):
            choice[r, k] = rng.integers(size)
    return choice


def sweep_metrics(success, violations, probabilities, random_choice, sizes, confidence):
    """Rows ``{L, strategy, p_s, p_s_low, p_s_high, violations_per_run}`` for every L.

    ``success[R, Lmax]``, ``violations[R, Lmax]``, ``probabilities[R, Lmax]`` of the candidates
    in draw order, ``random_choice[R, len(sizes)]``. Strategy ``expected_random`` has no
    interval (it is an expectation over the L candidates; its interval columns are NaN).
    """
    sizes = check_sizes(sizes)
    success = np.asarray(success, dtype=bool)
    violations = np.asarray(violations)
    runs = np.arange(success.shape[0])
    if sizes[-1] > success.shape[1]:
        raise ValueError(f"L = {sizes[-1]} exceeds the {success.shape[1]} simulated candidates")
    rows = []
    for k, size in enumerate(sizes):
        choices = {
            "random": random_choice[:, k],
            "learned": choose_learned(probabilities[:, :size]),
            "oracle": oracle_choice(success[:, :size], violations[:, :size]),
        }
        for strategy, choice in choices.items():
            chosen = success[runs, choice]
            low, high = wilson_interval(int(chosen.sum()), len(chosen), confidence)
            rows.append({"L": size, "strategy": strategy, "p_s": success_rate(chosen),
                         "p_s_low": 100 * low, "p_s_high": 100 * high,
                         "violations_per_run": float(violations[runs, choice].mean())})
        rows.append({"L": size, "strategy": "expected_random",
                     "p_s": success_rate(success[:, :size].mean(axis=1)),
                     "p_s_low": float("nan"), "p_s_high": float("nan"),
                     "violations_per_run": float(violations[:, :size].mean())})
    return rows


def sweep_cell(cell: Cell, model, sweep: CandidateSweepSpec, heading_encoding, confidence, *,
               reference=DEFAULT_REFERENCE):
    """The L-sweep rows of one cell (a :class:`safeinit.evaluation.cells.Cell`): ``sweep`` is
    a :class:`safeinit.core.specs.CandidateSweepSpec`; ``heading_encoding`` and ``reference`` are
    the feature map ``model`` was trained on; ``confidence`` the level of the Wilson intervals.
    Returns rows with the cell keys ``setting, n_vehicles, n_fixed`` first."""
    sizes = check_sizes(sweep.sizes)
    n_runs, largest = int(sweep.n_runs), sizes[-1]
    _, goals, candidates, _, _ = cell.draw(n_runs, largest)
    probabilities = score_candidates(model, candidates, goals, heading_encoding, reference)
    result = cell.simulate_candidates(goals, candidates)
    rows = sweep_metrics(result.success.reshape(n_runs, largest),
                         result.violations.reshape(n_runs, largest), probabilities,
                         random_choices(cell.seed, cell.setting, cell.n, cell.n_fixed, n_runs,
                                        sizes),
                         sizes, confidence)
    return [{"setting": cell.setting, "n_vehicles": cell.n, "n_fixed": cell.n_fixed, **row}
            for row in rows]


def plot_sweep(table, path, title=""):
    """One panel per N: ``p_s`` against L (log axis) for each strategy, one line per N_fixed
    (N_fixed = 0 solid); written atomically as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt


    ns = sorted(table["n_vehicles"].unique())
    fig, axes = plt.subplots(1, len(ns), figsize=(4.2 * len(ns), 3.6), sharey=True, squeeze=False)
    colours = {"random": "tab:orange", "learned": "tab:blue", "oracle": "tab:green",
               "expected_random": "tab:grey"}
    for ax, n in zip(axes[0], ns):
        sub = table[table["n_vehicles"] == n]
        for strategy, colour in colours.items():
            for f in sorted(sub["n_fixed"].unique()):
                rows = sub[(sub["strategy"] == strategy) & (sub["n_fixed"] == f)].sort_values("L")
                ax.plot(rows["L"], rows["p_s"], color=colour, marker="o" if f == 0 else None,
                        lw=2.0 if f == 0 else 0.8, alpha=1.0 if f == 0 else 0.5,
                        label=strategy.replace("_", " ") if f == 0 else None)
        ax.set_xscale("log")
        ax.set_xticks(sorted(table["L"].unique()))
        ax.get_xaxis().set_major_formatter(matplotlib.ticker.ScalarFormatter())
        ax.set_xlabel("candidates L")
        ax.set_title(f"N = {n} (thick: N_fixed = 0)")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("p_s (%)")
    axes[0][-1].legend(loc="lower right", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
