"""Figures of the report (matplotlib, Agg backend): value-grid slices, chosen starts, snapshots,
ROC curves and success rates per cell. Every function writes one PNG atomically."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from safeinit.core.io import atomic_path  # noqa: E402

COLORS = plt.rcParams["axes.prop_cycle"].by_key()["color"]


def _save(fig, path):
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    plt.close(fig)


#: Relative headings of the value-grid slices and their titles (no raw grid values).
SLICE_HEADINGS = ((0.0, "0"), (np.pi / 2, "\\pi/2"), (np.pi, "\\pi"), (-np.pi / 2, "-\\pi/2"))
LEARNED_STYLE = dict(color="tab:blue", marker="o", linestyle="-", label="learned choice")
RANDOM_STYLE = dict(color="tab:red", marker="s", linestyle="--", label="random choice")


def value_slice(grid, psi):
    """``V(x, y)`` at relative heading ``psi`` (rad), linear in ``psi`` between the two nearest
    grid slices (periodic): the slice of exactly ``psi``, whatever the grid's psi nodes."""
    dpsi = float(grid.psi[1] - grid.psi[0])
    f = ((psi - float(grid.psi[0])) / dpsi) % len(grid.psi)
    k = int(np.floor(f))
    t = f - k
    return (1.0 - t) * grid.values[:, :, k % len(grid.psi)] + t * grid.values[:, :, (k + 1) % len(grid.psi)]


def value_grid_slices(grid, path, threshold=1.5, headings=SLICE_HEADINGS):
    """``V(x, y)`` at the relative headings ``headings`` (``(psi in rad, TeX label)`` pairs) with
    the unsafe set (``V <= 0``, solid contour) and the conflict threshold (dashed)."""
    fig, axes = plt.subplots(1, len(headings), figsize=(4 * len(headings), 4), sharey=True)
    for ax, (psi, label) in zip(np.atleast_1d(axes), headings):
        V = value_slice(grid, psi).T
        mesh = ax.pcolormesh(grid.x, grid.y, V, shading="auto", cmap="RdBu", vmin=-10, vmax=10)
        ax.contour(grid.x, grid.y, V, levels=[0.0], colors="k", linewidths=1.5)
        ax.contour(grid.x, grid.y, V, levels=[threshold], colors="k", linestyles="--", linewidths=1)
        ax.set_title(f"relative heading $\\psi = {label}$")
        ax.set_xlabel("x (m, ahead of car i)")
        ax.set_aspect("equal")
    np.atleast_1d(axes)[0].set_ylabel("y (m, left of car i)")
    fig.colorbar(mesh, ax=axes, shrink=0.8,
                 label=f"V (m): solid V = 0 (unsafe inside), dashed V = {threshold:g}")
    meta = grid.metadata
    fig.suptitle(f"Pairwise value of car j relative to car i, v = {meta.get('speed'):g} m/s, "
                 f"R_c = {meta.get('danger_radius'):g} m")
    _save(fig, path)


def _arrows(ax, states, color, style, length=3.0, marker="o", label=None):
    """Vehicles as arrows of ``length`` m along their heading: a shaft in ``style`` from a
    ``marker`` at the position, and a head; ``label`` (legend) on the first one only."""
    for i, (x, y, th) in enumerate(states):
        tip = (x + length * np.cos(th), y + length * np.sin(th))
        ax.plot([x, tip[0]], [y, tip[1]], color=color, linestyle=style, lw=1.8)
        ax.plot(x, y, marker=marker, color=color, markersize=5, linestyle="none",
                label=label if i == 0 else None)
        ax.annotate("", xy=tip, xytext=(x + 0.7 * length * np.cos(th), y + 0.7 * length * np.sin(th)),
                    arrowprops=dict(arrowstyle="-|>", color=color, lw=1.2))


def arena_limit(*point_sets, margin=0.0, step=5.0):
    """Half-width (m) of a square arena centred on the origin holding every ``(..., 2+)`` point
    of ``point_sets`` (x, y in the last axis's first two entries) plus ``margin``, rounded up to
    a multiple of ``step``: the same extent for every panel of a figure."""
    reach = max(float(np.abs(np.asarray(p)[..., :2]).max()) for p in point_sets)
    return step * np.ceil((reach + margin) / step)


def outcome_text(success, violations):
    """``ok``, ``N violations`` or ``timeout`` (a failure without violation: not all arrived)."""
    if success:
        return "ok"
    return f"{int(violations)} violation{'s' if violations != 1 else ''}" if violations else "timeout"


def chosen_starts(runs, run_ids, path, setting_label, n_fixed=0):
    """The paper's Figure 1: the starts chosen by the classifier and at random for ``run_ids``.

    Learned and random differ in colour, marker and line style (legend); vehicle ``k``'s starts
    and its goal (star) carry its number. Axes in metres, the same square arena in every panel.
    """
    fig, axes = plt.subplots(1, len(run_ids), figsize=(4.6 * len(run_ids), 4.8), squeeze=False)
    lim = arena_limit(runs["candidates"], runs["goals"], margin=4.0)
    n = runs["goals"].shape[1]
    for ax, r in zip(axes[0], run_ids):
        goals = runs["goals"][r]
        outcomes = {}
        for name, style in (("learned", LEARNED_STYLE), ("random", RANDOM_STYLE)):
            choice = runs[f"{name}_choice"][r]
            starts = runs["candidates"][r, choice]
            _arrows(ax, starts, style["color"], style["linestyle"], marker=style["marker"],
                    label=style["label"])
            for k, (x, y, _) in enumerate(starts):
                ax.annotate(str(k + 1), (x, y), xytext=(-9, 4), textcoords="offset points",
                            fontsize=7, color=style["color"])
            outcomes[name] = outcome_text(runs["success"][r, choice], runs["violations"][r, choice])
        ax.plot(goals[:, 0], goals[:, 1], "*", color="k", markersize=10, linestyle="none",
                label="goals")
        for k, (x, y) in enumerate(goals):
            ax.annotate(str(k + 1), (x, y), xytext=(5, 3), textcoords="offset points", fontsize=8)
        ax.set_title(f"run {r}: learned {outcomes['learned']}, random {outcomes['random']}",
                     fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.grid(alpha=0.3)
    axes[0][0].legend(loc="lower left", fontsize=7)
    fig.suptitle(f"Chosen starts, {setting_label}, N = {n}, N_fixed = {n_fixed}")
    _save(fig, path)


def _draw_vehicles(ax, states, flying, t, danger_radius, trail=True):
    for k in range(states.shape[1]):
        c = COLORS[k % len(COLORS)]
        if trail:
            ax.plot(states[:t + 1, k, 0], states[:t + 1, k, 1], color=c, lw=0.8, alpha=0.6)
        if flying[t, k]:
            _arrows(ax, states[t, k:k + 1], c, "solid")
            ax.add_patch(plt.Circle(states[t, k, :2], danger_radius, fill=False, color=c,
                                    linestyle="dashdot"))


def snapshots(rows, goals, sim_params, path, title, *, n_times=4, convoy=None):
    """The paper's Figures 2 and 3: vehicles as arrows with their danger circles (radius
    ``sim_params.danger_radius``, m) and trails at ``n_times`` evenly spaced times, goals as
    stars, on one fixed square arena for every panel: the starts and goals plus the danger
    radius and one turning radius (v / w_max, m, ``sim_params.speed / sim_params.max_turn_rate``)
    of room around them, whatever the trajectories do (a vehicle farther out leaves the frame).
    ``sim_params`` is the :class:`~safeinit.sim.simulator.SimulationParams` the runs were
    simulated with (its ``dt``, s, converts steps to times).

    ``rows`` is a list of ``(label, result)`` with ``result`` a :class:`SimulationResult` of one
    run recorded with ``record=True`` (``states[1, T+1, N, 3]``, ``flying[1, T+1, N]``); every
    row is the same run from another start set (``goals[N, 2]``, m). ``convoy``, if given, is
    ``(label, result, goals)`` of a run that timed out: drawn as a last, wider row of one panel
    with the whole trajectories (vehicles that keep flying past their goals).
    """
    danger_radius, dt = sim_params.danger_radius, sim_params.dt
    turn_radius = sim_params.speed / sim_params.max_turn_rate
    n_rows = len(rows) + (convoy is not None)
    fig, axes = plt.subplots(n_rows, n_times, figsize=(3.6 * n_times, 3.6 * n_rows), squeeze=False,
                             layout="constrained")
    lim = arena_limit(goals, *[result.states[0, 0] for _, result in rows],
                      margin=danger_radius + turn_radius)
    for row, (label, result) in zip(axes, rows):
        states, flying = result.states[0], result.flying[0]
        last = int(result.steps[0])
        for ax, t in zip(row, np.linspace(0, last, n_times).round().astype(int)):
            _draw_vehicles(ax, states, flying, t, danger_radius)
            for k, g in enumerate(goals):
                ax.plot(*g, "*", color=COLORS[k % len(COLORS)], markersize=10)
            ax.set_title(f"{label}: t = {t * dt:.1f} s", fontsize=9)
            ax.set_aspect("equal")
            ax.set_xlim(-lim, lim)
            ax.set_ylim(-lim, lim)
            ax.set_xlabel("x (m)", fontsize=8)
        row[0].set_ylabel("y (m)", fontsize=8)
    if convoy is not None:
        label, result, convoy_goals = convoy
        row = axes[-1]
        for ax in row[1:]:
            ax.remove()
        ax = row[0]
        states, flying = result.states[0], result.flying[0]
        last = int(result.steps[0])
        _draw_vehicles(ax, states, flying, last, danger_radius)
        for k, g in enumerate(convoy_goals):
            ax.plot(*g, "*", color=COLORS[k % len(COLORS)], markersize=8)
        ax.set_title(f"{label}: t = {last * dt:.1f} s (timeout)", fontsize=9)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x (m)", fontsize=8)
        ax.set_ylabel("y (m)", fontsize=8)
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
    """``p_s`` of learned, random, expected-random and oracle per (N, N_fixed) with intervals;
    learned and random in the colours of the chosen-starts figure."""
    strategies = {"learned": LEARNED_STYLE["color"], "random": RANDOM_STYLE["color"],
                  "expected_random": "lightsalmon", "oracle": "0.6"}
    labels = [f"N={n}\nfix {f}" for n, f in zip(long_df["n_vehicles"], long_df["n_fixed"])]
    x = np.arange(len(long_df))
    width = 0.2
    fig, ax = plt.subplots(figsize=(max(6, 0.9 * len(x)), 4.4))
    for s, (strategy, color) in enumerate(strategies.items()):
        mid = long_df[f"{strategy}_p_s"].to_numpy(dtype=float)
        lo = long_df[f"{strategy}_p_s_low"].to_numpy(dtype=float)
        hi = long_df[f"{strategy}_p_s_high"].to_numpy(dtype=float)
        ax.bar(x + (s - 1.5) * width, mid, width, label=strategy.replace("_", " "), color=color,
               yerr=np.vstack([mid - lo, hi - mid]), capsize=2)
    ax.set_xticks(x, labels, fontsize=8)
    ax.set_xlabel("cell: number of vehicles N, fixed vehicles N_fixed")
    ax.set_ylabel("success rate p_s (%)")
    ax.set_ylim(0, 105)
    ax.set_title(title)
    ax.legend(fontsize=8, ncol=4, loc="upper center", bbox_to_anchor=(0.5, -0.2))
    _save(fig, path)


SELECTOR_MARKERS = "osD^vP*Xh<>"


def _finish_panels(fig, axes, ylabel, title, path, *, columns, below, bottom):
    """A row of panels finished alike: the y label on the first, one legend of the first panel's
    lines under the row (at most ``columns`` per line, ``below`` of the figure's height under its
    bottom edge, the panels kept above ``bottom``), the title, the file."""
    axes[0][0].set_ylabel(ylabel)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), columns), fontsize=8,
               bbox_to_anchor=(0.5, -below))
    fig.suptitle(title)
    fig.tight_layout(rect=(0, bottom, 1, 1))
    _save(fig, path)


def selector_closure(tables, path, title="Share of the expected-random -> oracle gap closed per cell"):
    """One panel per setting (``tables``: ``{setting: tables/<setting>_selectors.csv as a
    DataFrame}``): x the cells (N, N_fixed), y the share of the gap closed (``gap_closed``; 0 =
    expected random, 1 = oracle), one line per selector in table order. Cells with no gap (NaN)
    leave a hole in the line."""
    settings = list(tables)
    fig, axes = plt.subplots(1, len(settings), figsize=(6.5 * len(settings), 4.6), sharey=True,
                             squeeze=False)
    for ax, setting in zip(axes[0], settings):
        df = tables[setting]
        cells = df[df["n_vehicles"].astype(str) != "all"].copy()
        cells["_n"] = cells["n_vehicles"].astype(int)
        cells["_f"] = cells["n_fixed"].astype(int)
        order = cells[["_n", "_f"]].drop_duplicates().sort_values(["_n", "_f"])
        keys = list(zip(order["_n"], order["_f"]))
        x = np.arange(len(keys))
        for k, (name, group) in enumerate(cells.groupby("selector", sort=False)):
            y = group.set_index(["_n", "_f"])["gap_closed"].reindex(keys).to_numpy(dtype=float)
            ax.plot(x, y, marker=SELECTOR_MARKERS[k % len(SELECTOR_MARKERS)], markersize=4,
                    color=COLORS[k % len(COLORS)], lw=1.3, label=name)
        ax.axhline(0.0, color="0.5", lw=0.8, linestyle=":")
        ax.axhline(1.0, color="0.5", lw=0.8, linestyle=":")
        ax.set_xticks(x, [f"N={n}\nfix {f}" for n, f in keys], fontsize=7)
        ax.set_xlabel("cell: number of vehicles N, fixed vehicles N_fixed")
        ax.set_title(setting)
    _finish_panels(fig, axes, "share of the gap closed (0 random, 1 oracle)", title, path,
                   columns=9, below=0.04, bottom=0.06)


def showcase_runs(runs, count, random_failure="violation"):
    """Indices of the evaluation runs worth drawing, best first, ``count`` of them at most.

    ``runs`` holds ``success[R, L]``, ``violations[R, L]``, ``learned_choice[R]`` and
    ``random_choice[R]`` (an ``evaluate_cell`` runs file). Runs where the learned choice
    succeeded and the random choice failed in the way ``random_failure`` names
    (``"violation"``: at least one violation; ``"timeout"``: no violation, not all arrived;
    ``"any"``) come first, then runs where random failed that way whatever learned did, then runs
    where learned succeeded and random failed otherwise, then the rest; by run index within each
    group. Deterministic: the figure shows the same run for the same file.
    """
    r = np.arange(len(runs["learned_choice"]))
    ok_l = runs["success"][r, runs["learned_choice"]].astype(bool)
    ok_r = runs["success"][r, runs["random_choice"]].astype(bool)
    viol_r = runs["violations"][r, runs["random_choice"]] > 0
    failed_as = {"violation": ~ok_r & viol_r, "timeout": ~ok_r & ~viol_r, "any": ~ok_r}
    if random_failure not in failed_as:
        raise ValueError(f"random_failure must be one of {sorted(failed_as)}, not {random_failure!r}")
    wanted = failed_as[random_failure]
    groups = [ok_l & wanted, ~ok_l & wanted, ok_l & ~ok_r & ~wanted]
    rest = ~(groups[0] | groups[1] | groups[2])
    order = np.concatenate([r[g] for g in (*groups, rest)])
    return [int(i) for i in order[:count]]


def timeout_runs(runs, strategy="random"):
    """Runs whose ``strategy`` choice failed without a violation (a timeout), by run index."""
    r = np.arange(len(runs[f"{strategy}_choice"]))
    choice = runs[f"{strategy}_choice"]
    failed = ~runs["success"][r, choice].astype(bool)
    return [int(i) for i in r[failed & (runs["violations"][r, choice] == 0)]]


def robust_levels(table, levels, path, title="Success under model mismatch (pooled over the cells)"):
    """One panel per setting (``table``: tables/robust_selectors.csv as a DataFrame): x the
    disturbance levels in the order ``levels``, y the pooled ``p_s`` (%) with its Wilson interval
    as error bars, one line per selector in table order; a selector trained on nominal data
    (``<name>_nominal``) dashed, in the colour of ``<name>``."""
    pooled = table[table["n_vehicles"].astype(str) == "all"]
    settings = list(dict.fromkeys(pooled["setting"]))
    fig, axes = plt.subplots(1, len(settings), figsize=(6.0 * len(settings), 4.6), sharey=True,
                             squeeze=False)
    x = np.arange(len(levels))
    for ax, setting in zip(axes[0], settings):
        mine = pooled[pooled["setting"] == setting]
        bases = list(dict.fromkeys(n.removesuffix("_nominal") for n in mine["selector"]))
        for k, (name, group) in enumerate(mine.groupby("selector", sort=False)):
            g = group.set_index("level").reindex(list(levels))
            p = g["p_s"].to_numpy(dtype=float)
            err = np.vstack([p - g["p_s_low"].to_numpy(dtype=float),
                             g["p_s_high"].to_numpy(dtype=float) - p])
            c = bases.index(name.removesuffix("_nominal"))
            ax.errorbar(x + 0.03 * (k - 4), p, yerr=err, capsize=2, lw=1.3, markersize=4,
                        marker=SELECTOR_MARKERS[c % len(SELECTOR_MARKERS)],
                        color=COLORS[c % len(COLORS)], label=name,
                        linestyle="--" if name.endswith("_nominal") else "-")
        ax.set_xticks(x, list(levels))
        ax.set_xlabel("disturbance level")
        ax.set_title(setting)
    _finish_panels(fig, axes, "p_s (%), scoring draw", title, path, columns=6, below=0.0,
                   bottom=0.12)
