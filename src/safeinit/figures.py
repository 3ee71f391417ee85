"""Figures of the report (matplotlib, Agg backend): value-grid slices, chosen starts, snapshots,
ROC curves and success rates per cell. Every function writes one PNG atomically."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .io import atomic_path  # noqa: E402

COLORS = plt.rcParams["axes.prop_cycle"].by_key()["color"]


def _save(fig, path):
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    plt.close(fig)


def value_grid_slices(grid, path, threshold=1.5, headings=(0.0, np.pi / 2, np.pi, -np.pi / 2)):
    """``V(x, y)`` at a few relative headings with the unsafe set (``V <= 0``) and the band."""
    fig, axes = plt.subplots(1, len(headings), figsize=(4 * len(headings), 4), sharey=True)
    for ax, psi in zip(np.atleast_1d(axes), headings):
        k = int(np.argmin(np.abs(np.angle(np.exp(1j * (grid.psi - psi))))))
        V = grid.values[:, :, k].T
        mesh = ax.pcolormesh(grid.x, grid.y, V, shading="auto", cmap="RdBu", vmin=-10, vmax=10)
        ax.contour(grid.x, grid.y, V, levels=[0.0], colors="k", linewidths=1.5)
        ax.contour(grid.x, grid.y, V, levels=[threshold], colors="k", linestyles="--", linewidths=1)
        ax.set_title(f"psi = {grid.psi[k]:.2f} rad")
        ax.set_xlabel("x (m, ahead of car i)")
        ax.set_aspect("equal")
    np.atleast_1d(axes)[0].set_ylabel("y (m, left of car i)")
    fig.colorbar(mesh, ax=axes, shrink=0.8, label="V (m): solid V = 0, dashed V = threshold")
    meta = grid.metadata
    fig.suptitle(f"Pairwise value, v = {meta.get('speed')}, R_c = {meta.get('danger_radius')}")
    _save(fig, path)


def _arrows(ax, states, color, style, length=3.0):
    """Vehicles as arrows of ``length`` m along their heading: a shaft in ``style`` from a dot at
    the position, and a head."""
    for x, y, th in states:
        tip = (x + length * np.cos(th), y + length * np.sin(th))
        ax.plot([x, tip[0]], [y, tip[1]], color=color, linestyle=style, lw=1.8)
        ax.plot(x, y, "o", color=color, markersize=3)
        ax.annotate("", xy=tip, xytext=(x + 0.7 * length * np.cos(th), y + 0.7 * length * np.sin(th)),
                    arrowprops=dict(arrowstyle="-|>", color=color, lw=1.2))


def chosen_starts(runs, run_ids, path):
    """The paper's Figure 1: learned (solid) and random (dash-dot) starts, goals in the same colour."""
    fig, axes = plt.subplots(1, len(run_ids), figsize=(4.2 * len(run_ids), 4.2), squeeze=False)
    for ax, r in zip(axes[0], run_ids):
        learned = runs["candidates"][r, runs["learned_choice"][r]]
        random = runs["candidates"][r, runs["random_choice"][r]]
        goals = runs["goals"][r]
        for k in range(goals.shape[0]):
            c = COLORS[k % len(COLORS)]
            _arrows(ax, learned[k:k + 1], c, "solid")
            _arrows(ax, random[k:k + 1], c, "dashdot")
            ax.plot(*goals[k], marker="*", color=c, markersize=12)
        ax.plot([], [], color="gray", label="learned")
        ax.plot([], [], color="gray", linestyle="dashdot", label="random")
        ok_l = bool(runs["success"][r, runs["learned_choice"][r]])
        ok_r = bool(runs["success"][r, runs["random_choice"][r]])
        ax.set_title(f"run {r}: learned {'ok' if ok_l else 'fail'}, random {'ok' if ok_r else 'fail'}")
        ax.set_aspect("equal")
        ax.legend(loc="lower right", fontsize=8)
        lim = np.abs(np.concatenate([learned[:, :2], goals])).max() + 3
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
    _save(fig, path)


def snapshots(rows, danger_radius, dt, path, title, n_times=4):
    """The paper's Figures 2 and 3: vehicles as arrows with their danger circles at a few times.

    ``rows`` is a list of ``(label, result)`` with ``result`` a :class:`SimulationResult` of one
    run recorded with ``record=True`` (``states[1, T+1, N, 3]``, ``flying[1, T+1, N]``); each row
    of the figure shows one of them at ``n_times`` evenly spaced steps.
    """
    fig, axes = plt.subplots(len(rows), n_times, figsize=(3.6 * n_times, 3.6 * len(rows)),
                             squeeze=False)
    for row, (label, result) in zip(axes, rows):
        states, flying = result.states[0], result.flying[0]
        last = int(result.steps[0])
        lim = np.abs(states[:last + 1, :, :2]).max() + 2
        for ax, t in zip(row, np.linspace(0, last, n_times).round().astype(int)):
            for k in range(states.shape[1]):
                c = COLORS[k % len(COLORS)]
                ax.plot(states[:t + 1, k, 0], states[:t + 1, k, 1], color=c, lw=0.8, alpha=0.6)
                if flying[t, k]:
                    _arrows(ax, states[t, k:k + 1], c, "solid")
                    ax.add_patch(plt.Circle(states[t, k, :2], danger_radius, fill=False, color=c,
                                            linestyle="dashdot"))
            ax.set_title(f"{label}: t = {t * dt:.1f} s", fontsize=9)
            ax.set_aspect("equal")
            ax.set_xlim(-lim, lim)
            ax.set_ylim(-lim, lim)
    fig.suptitle(title)
    _save(fig, path)


def roc_curves(reports, path, title):
    """Validation ROC curves of every model of one (setting, N)."""
    fig, ax = plt.subplots(figsize=(4.5, 4.5))
    for report in reports:
        roc = report["validation_roc"]
        ax.plot(roc["fpr"], roc["tpr"], label=f"{report['kind']} (AUC {report['validation']['auc']:.3f})")
    ax.plot([0, 1], [0, 1], color="gray", linestyle=":")
    ax.set_xlabel("false positive rate")
    ax.set_ylabel("true positive rate")
    ax.set_title(title)
    ax.legend(loc="lower right", fontsize=8)
    _save(fig, path)


def success_by_cell(long_df, path, title):
    """``p_s`` of learned, random, expected-random and oracle per (N, N_fixed) with intervals."""
    strategies = ["learned", "random", "expected_random", "oracle"]
    labels = [f"N={n}\nfix {f}" for n, f in zip(long_df["n_vehicles"], long_df["n_fixed"])]
    x = np.arange(len(long_df))
    width = 0.2
    fig, ax = plt.subplots(figsize=(max(6, 0.9 * len(x)), 4))
    for s, strategy in enumerate(strategies):
        mid = long_df[f"{strategy}_p_s"].to_numpy(dtype=float)
        lo = long_df[f"{strategy}_p_s_low"].to_numpy(dtype=float)
        hi = long_df[f"{strategy}_p_s_high"].to_numpy(dtype=float)
        ax.bar(x + (s - 1.5) * width, mid, width, label=strategy.replace("_", " "),
               yerr=np.vstack([mid - lo, hi - mid]), capsize=2)
    ax.set_xticks(x, labels, fontsize=8)
    ax.set_ylabel("success rate p_s (%)")
    ax.set_ylim(0, 105)
    ax.set_title(title)
    ax.legend(fontsize=8, ncol=4, loc="lower center")
    _save(fig, path)
