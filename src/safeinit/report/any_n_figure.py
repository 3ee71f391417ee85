"""The figure of ``any_n``: the share of the gap closed against N (docs/method.md, "One selector
for any N")."""

from __future__ import annotations

import pandas as pd

from safeinit.evaluation.any_n import closure_by_n
from safeinit.report.figures import COLORS, SELECTOR_MARKERS, _finish_panels, plt


def any_n_closure(table_paths, path, title="Share of the expected-random -> oracle gap closed, "
                                           "mean over each N's cells"):
    """One panel per setting (``table_paths``: ``{setting: tables/<setting>_any_n.csv}``): x the
    number of vehicles N, y the mean share of the gap closed over that N's cells (0 = expected
    random, 1 = oracle), one line per selector; the N set_net_any was trained on shaded, the
    zero-shot N marked by a dashed line before them. Returns ``{setting: closure_by_n table}``
    (what was drawn)."""
    settings = list(table_paths)
    fig, axes = plt.subplots(1, len(settings), figsize=(6.0 * len(settings), 4.4), sharey=True,
                             squeeze=False)
    drawn = {}
    for ax, setting in zip(axes[0], settings):
        table = pd.read_csv(table_paths[setting], dtype={"n_vehicles": str, "n_fixed": str})
        closure = closure_by_n(table)
        drawn[setting] = closure
        per_n = table[(table["n_fixed"] == "all")
                      & ~table["n_vehicles"].isin(["evaluated", "zero_shot"])]
        trained = sorted(int(n) for n in per_n.loc[per_n["in_training"], "n_vehicles"].unique())
        zero_shot = sorted(int(n) for n in per_n.loc[per_n["zero_shot"], "n_vehicles"].unique())
        for n in trained:
            ax.axvspan(n - 0.5, n + 0.5, color="0.92", lw=0,
                       label="N in set_net_any's training" if n == trained[0] else None)
        if zero_shot:
            ax.axvline(min(zero_shot) - 0.5, color="0.4", lw=1.0, linestyle="--",
                       label="zero-shot N (never trained on)")
        ns = [int(n) for n in closure.columns]
        for k, name in enumerate(closure.index):
            ax.plot(ns, closure.loc[name].to_numpy(dtype=float),
                    marker=SELECTOR_MARKERS[k % len(SELECTOR_MARKERS)], markersize=5,
                    color=COLORS[k % len(COLORS)], lw=1.4, label=name)
        ax.axhline(0.0, color="0.5", lw=0.8, linestyle=":")
        ax.axhline(1.0, color="0.5", lw=0.8, linestyle=":")
        ax.set_xticks(ns)
        ax.set_xlabel("number of vehicles N")
        ax.set_title(setting)
    _finish_panels(fig, axes, "share of the gap closed (0 random, 1 oracle)", title, path,
                   columns=5, below=0.06, bottom=0.1)
    return drawn
