"""Figures of the report (matplotlib, Agg backend): value-grid slices, chosen starts, snapshots,
ROC curves and success rates per cell. Every function writes one PNG atomically."""

from dataclasses import dataclass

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
    return fig


ARROW_LENGTH = 3.0  # m: a vehicle's arrow along its heading


def _arrows(ax, states, color, style, length=ARROW_LENGTH, marker="o", label=None):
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


def setting_arena(point_sets, danger_radius):
    """The one arena half-width (m) of every figure of a (setting, N) that draws vehicles
    (chosen starts, snapshots): every point of ``point_sets`` (starts, candidates, goals, recorded
    trajectories) with room for a danger circle (``danger_radius``, m) or an arrow and its number
    around it."""
    return arena_limit(*point_sets, margin=max(danger_radius, ARROW_LENGTH + 1.0))


def outcome_text(success, violations):
    """``ok``, ``N violations`` or ``timeout`` (a failure without violation: not all arrived)."""
    if success:
        return "ok"
    return f"{int(violations)} violation{'s' if violations != 1 else ''}" if violations else "timeout"


# Label offsets (points) tried around an anchor, nearest first: a vehicle's number goes where it
# covers no marker, arrow or other number.
_LABEL_OFFSETS = [(r * np.cos(a), r * np.sin(a)) for r in (8.0, 13.0, 19.0)
                  for a in np.deg2rad([225, 135, 315, 45, 180, 0, 270, 90])]


def _obstacle_boxes(ax, renderer, pad=2.5):
    """Display-space boxes of what numbers must not cover: every marker and arrow shaft of ``ax``
    (the shafts as boxes around points along them), each grown by ``pad`` pixels."""
    from matplotlib.transforms import Bbox

    boxes = []
    for line in ax.get_lines():
        xy = ax.transData.transform(line.get_xydata())
        if len(xy) == 2 and line.get_marker() in ("None", "", None):  # a shaft: points along it
            xy = xy[0] + np.linspace(0.0, 1.0, 9)[:, None] * (xy[1] - xy[0])
            half = 0.5 * line.get_linewidth() * renderer.points_to_pixels(1.0) + pad
        else:
            half = 0.5 * renderer.points_to_pixels(line.get_markersize()) + pad
        boxes += [Bbox.from_extents(x - half, y - half, x + half, y + half) for x, y in xy]
    for arrow in ax.texts:
        if getattr(arrow, "arrow_patch", None) is not None:
            boxes.append(arrow.arrow_patch.get_window_extent(renderer).padded(pad))
    return boxes


def place_labels(ax, labels, **text_kw):
    """Write ``labels`` (``[(text, (x, y) in data units, colour, font size)]``) each at the first offset of
    :data:`_LABEL_OFFSETS` where it overlaps no marker, arrow or label already placed (the one
    with the fewest overlaps where none is free). Needs the axes' final limits and position
    (``figure.draw_without_rendering()`` first, under an equal aspect). Returns the texts."""
    renderer = ax.figure.canvas.get_renderer()
    taken = _obstacle_boxes(ax, renderer)
    placed = []
    for text, xy, color, size in labels:
        best = None
        for dx, dy in _LABEL_OFFSETS:
            t = ax.annotate(text, xy, xytext=(dx, dy), textcoords="offset points", ha="center",
                            va="center", color=color, fontsize=size, **text_kw)
            box = t.get_window_extent(renderer)
            hits = sum(box.overlaps(b) for b in taken)
            if best is None or hits < best[0]:
                if best is not None:
                    best[1].remove()
                best = (hits, t, box)
            else:
                t.remove()
            if hits == 0:
                break
        taken.append(best[2])
        placed.append(best[1])
    return placed


def chosen_starts(runs, run_ids, path, setting_label, n_fixed=0, arena=None):
    """The paper's Figure 1: the starts chosen by the classifier and at random for ``run_ids``.

    Learned and random differ in colour, marker and line style (legend); vehicle ``k``'s starts
    and its goal (star) carry its number, placed where it covers no marker, arrow or other number
    (:func:`place_labels`). Axes in metres, the same square arena (half-width ``arena``, m; by
    default :func:`setting_arena` of the candidates and goals) in every panel. Returns the figure.
    """
    fig, axes = plt.subplots(1, len(run_ids), figsize=(4.6 * len(run_ids), 4.8), squeeze=False)
    lim = arena if arena is not None else setting_arena([runs["candidates"], runs["goals"]], 0.0)
    n = runs["goals"].shape[1]
    numbers = {}  # axes -> its labels, placed together once the layout is final
    for ax, r in zip(axes[0], run_ids):
        goals = runs["goals"][r]
        outcomes = {}
        for name, style in (("learned", LEARNED_STYLE), ("random", RANDOM_STYLE)):
            choice = runs[f"{name}_choice"][r]
            starts = runs["candidates"][r, choice]
            _arrows(ax, starts, style["color"], style["linestyle"], marker=style["marker"],
                    label=style["label"])
            numbers.setdefault(ax, []).extend(
                (str(k + 1), (x, y), style["color"], 7) for k, (x, y, _) in enumerate(starts))
            outcomes[name] = outcome_text(runs["success"][r, choice], runs["violations"][r, choice])
        ax.plot(goals[:, 0], goals[:, 1], "*", color="k", markersize=10, linestyle="none",
                label="goals")
        numbers[ax].extend((str(k + 1), (x, y), "k", 8) for k, (x, y) in enumerate(goals))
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
    fig.draw_without_rendering()  # the final axes positions (equal aspect)
    for ax, labels in numbers.items():
        place_labels(ax, labels)
    _save(fig, path)
    return fig


@dataclass
class Replay:
    """One recorded run of the snapshots figure: ``label`` (its row's title), ``result`` a
    :class:`~safeinit.sim.simulator.SimulationResult` of one run recorded with ``record=True``
    (``states[1, T+1, N, 3]``, ``flying[1, T+1, N]``), its ``goals[N, 2]`` (m) and
    ``fixed_mask[N]`` (vehicles whose start was given, not chosen; None: none)."""

    label: str
    result: object
    goals: np.ndarray
    fixed_mask: np.ndarray | None = None

    @property
    def states(self):
        return self.result.states[0]

    @property
    def flying(self):
        return self.result.flying[0]

    @property
    def last(self):
        """The run's last simulated step."""
        return int(self.result.steps[0])

    def fixed(self):
        n = self.states.shape[1]
        return np.zeros(n, bool) if self.fixed_mask is None else np.asarray(self.fixed_mask, bool)


def replay_points(replays):
    """The goals and recorded states (to each run's end) of ``replays``: what an arena holds."""
    return [r.goals for r in replays] + [r.states[:r.last + 1] for r in replays]


def violation_events(states, flying, last, danger_radius):
    """Every violation of a recorded run as the simulator counts them
    (:mod:`safeinit.sim.simulator`: each unordered pair of flying vehicles within
    ``danger_radius`` m at each step ``0..last``): ``[V, 5]`` rows ``(step, i, j, x, y)``, the
    place ``(x, y)`` (m) the pair's midpoint, by step then pair."""
    i, j = np.triu_indices(states.shape[1], 1)
    pos = states[:last + 1, :, :2]
    gap = pos[:, j] - pos[:, i]
    hit = (flying[:last + 1, i] & flying[:last + 1, j]
           & (np.hypot(gap[..., 0], gap[..., 1]) <= danger_radius))
    t, p = np.nonzero(hit)
    mid = 0.5 * (pos[t, i[p]] + pos[t, j[p]])
    return np.column_stack([t, i[p], j[p], mid]).reshape(-1, 5)


def violation_episodes(events):
    """The violations of :func:`violation_events` grouped into episodes: one pair within the
    danger radius on consecutive steps. ``[(i, j, first step, last step, x, y)]`` (the place
    where it began), by first step."""
    episodes = []
    for i, j in sorted({(int(e[1]), int(e[2])) for e in events}):
        mine = events[(events[:, 1] == i) & (events[:, 2] == j)]
        breaks = np.flatnonzero(np.diff(mine[:, 0]) > 1) + 1
        for part in np.split(mine, breaks):
            episodes.append((i, j, int(part[0, 0]), int(part[-1, 0]), part[0, 3], part[0, 4]))
    return sorted(episodes, key=lambda e: (e[2], e[0], e[1]))


def episode_text(episode, dt):
    """``"1-2, 3.5-4.0 s"``: the pair (vehicle numbers from 1) and when (s) it was too close."""
    i, j, first, last = episode[:4]
    when = f"{first * dt:.1f}" + (f"-{last * dt:.1f}" if last > first else "")
    return f"{i + 1}-{j + 1}, {when} s"


VIOLATION_STYLE = dict(marker="X", color="k", markersize=7, linestyle="none")
FIXED_MARKER = "s"


def _draw_vehicles(ax, replay, t, danger_radius):
    """The vehicles of ``replay`` at step ``t``: trails up to ``t``; flying ones as arrows (a
    square at a fixed vehicle's position, a circle at a movable one's) with their danger
    circles; goals as stars, all in the vehicle's colour."""
    states, flying, fixed = replay.states, replay.flying, replay.fixed()
    for k in range(states.shape[1]):
        c = COLORS[k % len(COLORS)]
        ax.plot(states[:t + 1, k, 0], states[:t + 1, k, 1], color=c, lw=0.8, alpha=0.6)
        if flying[t, k]:
            _arrows(ax, states[t, k:k + 1], c, "solid", marker=FIXED_MARKER if fixed[k] else "o")
            ax.add_patch(plt.Circle(states[t, k, :2], danger_radius, fill=False, color=c,
                                    linestyle="dashdot"))
        ax.plot(*replay.goals[k], "*", color=c, markersize=10)


def _mark_violations(ax, events, t, dt, annotate):
    """An X at every violation up to step ``t``; with ``annotate``, each episode's pair and time."""
    up_to = events[events[:, 0] <= t]
    if len(up_to):
        ax.plot(up_to[:, 3], up_to[:, 4], **VIOLATION_STYLE)
    if annotate:
        for episode in violation_episodes(up_to):
            ax.annotate(episode_text(episode, dt), episode[4:6], xytext=(4, -9),
                        textcoords="offset points", fontsize=6.5,
                        bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.8))


def _snapshot_legend(fig, n, danger_radius, any_fixed):
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=COLORS[k % len(COLORS)], lw=2, label=f"vehicle {k + 1}")
               for k in range(n)]
    handles += [
        Line2D([], [], color="k", marker="o", markersize=5, lw=1.8, label="vehicle, arrow along its heading"),
        Line2D([], [], color="k", lw=0.8, alpha=0.6, label="trail"),
        Line2D([], [], color="k", linestyle="dashdot", lw=1, label=f"danger circle, R_c = {danger_radius:g} m"),
        Line2D([], [], color="k", marker="*", markersize=10, linestyle="none", label="goal"),
        Line2D([], [], label="violation (pair within R_c)", **VIOLATION_STYLE)]
    if any_fixed:
        handles.append(Line2D([], [], color="k", marker=FIXED_MARKER, markersize=5, lw=1.8,
                              label="fixed vehicle (start given, not chosen)"))
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 6), fontsize=8)


def snapshots(rows, sim_params, path, title, *, n_times=4, convoy=None, arena=None):
    """The paper's Figures 2 and 3: one row per :class:`Replay` of ``rows`` (the same run from
    other start sets), each at the same ``n_times`` evenly spaced times from 0 to the longest
    row's end: vehicles as arrows with their danger circles (radius ``sim_params.danger_radius``,
    m) and trails, goals as stars, fixed vehicles with a square, every violation up to that time
    an X (the row's last panel names each episode: pair, time), a legend of all of it; one fixed
    square arena of half-width ``arena`` (m; by default :func:`setting_arena` of the rows' goals
    and recorded states) in every panel. ``sim_params`` is the
    :class:`~safeinit.sim.simulator.SimulationParams` the runs were simulated with (its ``dt``,
    s, converts steps to times).

    ``convoy``, a :class:`Replay` of another run that timed out, is a last row of one panel
    titled as that run, with its whole trajectories (vehicles that keep flying past their goals)
    on the same arena, or on a larger one of its own (named in its title) where they leave it:
    a convoy can fly far past its goals before t_max. Returns the figure.
    """
    danger_radius, dt = sim_params.danger_radius, sim_params.dt
    replays = [*rows, *([convoy] if convoy is not None else [])]
    lim = arena if arena is not None else setting_arena(replay_points(rows), danger_radius)
    limits = {id(r): lim for r in rows}
    if convoy is not None:
        limits[id(convoy)] = max(lim, setting_arena(replay_points([convoy]), danger_radius))
    fig, axes = plt.subplots(len(replays), n_times, figsize=(3.6 * n_times, 3.6 * len(replays) + 0.8),
                             squeeze=False, layout="constrained")
    times = np.linspace(0, max(r.last for r in rows), n_times).round().astype(int)
    panels = [(row, list(zip(axes_row, times))) for row, axes_row in zip(rows, axes)]
    if convoy is not None:
        for ax in axes[-1][1:]:
            ax.remove()
        panels.append((convoy, [(axes[-1][0], convoy.last)]))
    for replay, row in panels:
        events = violation_events(replay.states, replay.flying, replay.last, danger_radius)
        if len(events) != int(replay.result.violations[0]):
            raise ValueError(f"snapshots: {replay.label}: {len(events)} violations in the "
                             f"recorded states, the run counted {int(replay.result.violations[0])}")
        for k, (ax, t) in enumerate(row):
            _draw_vehicles(ax, replay, min(t, len(replay.states) - 1), danger_radius)
            _mark_violations(ax, events, t, dt, annotate=k == len(row) - 1)
            ax.set_title(f"{replay.label}: t = {t * dt:.1f} s", fontsize=9)
            ax.set_aspect("equal")
            ax.set_xlim(-limits[id(replay)], limits[id(replay)])
            ax.set_ylim(-limits[id(replay)], limits[id(replay)])
            ax.set_xlabel("x (m)", fontsize=8)
        row[0][0].set_ylabel("y (m)", fontsize=8)
        marked = f"{len(events)} violation{'s' if len(events) != 1 else ''} marked"
        if replay is convoy:
            own = (f"; its own arena, +-{limits[id(convoy)]:g} m" if limits[id(convoy)] > lim
                   else "")
            row[0][0].set_title("")
            row[0][0].set_title(f"{convoy.label} (another run): the whole run to t = "
                                f"{convoy.last * dt:.1f} s, timeout; {marked}{own}", fontsize=9,
                                loc="left")
        else:
            row[-1][0].set_title(f"{replay.label}: t = {row[-1][1] * dt:.1f} s; {marked}",
                                 fontsize=9)
    _snapshot_legend(fig, replays[0].states.shape[1], danger_radius,
                     any(r.fixed().any() for r in replays))
    fig.suptitle(title)
    _save(fig, path)
    return fig


def _roc_panel(ax, curves, title):
    """``curves``: ``[(label, {"fpr": [...], "tpr": [...]})]`` and the chance diagonal."""
    for label, roc in curves:
        ax.plot(roc["fpr"], roc["tpr"], label=label)
    ax.plot([0, 1], [0, 1], color="gray", linestyle=":")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_aspect("equal")
    ax.set_xlabel("false positive rate")
    ax.set_title(title, fontsize=9)
    ax.legend(loc="lower right", fontsize=7)


def selector_roc_label(report):
    """``"set_net (AUC 0.812, within-scene 0.700)"``: a selector report's validation AUC and, where
    it was judged on held-out scenes, its within-scene AUC."""
    label = f"{report['selector']} (AUC {report['validation']['auc']:.3f}"
    within = report.get("within_scene", {}).get("within_scene_auc")
    return label + (f", within-scene {within:.3f})" if within is not None else ")")


def roc_curves(reports, path, title, selector_reports=()):
    """Validation ROC curves of every model of one (setting, N) (``reports``: the models'
    reports, with ``validation_roc``) and, in a second panel beside it, of every trained
    selector (``selector_reports``: the reports of the rules train_selector_<name>; a scene
    selector's validation set is its held-out scenes' candidates). Returns the figure."""
    panels = [("models, validation split",
               [(f"{r['kind']} (AUC {r['validation']['auc']:.3f})", r["validation_roc"])
                for r in reports])]
    if selector_reports:
        panels.append(("selectors, held-out validation",
                       [(selector_roc_label(r), r["validation_roc"]) for r in selector_reports]))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.5 * len(panels), 4.7), squeeze=False)
    for ax, (heading, curves) in zip(axes[0], panels):
        _roc_panel(ax, curves, heading if len(panels) > 1 else title)
    axes[0][0].set_ylabel("true positive rate")
    if len(panels) > 1:
        fig.suptitle(title)
    fig.tight_layout()
    _save(fig, path)
    return fig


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
    return fig


SELECTOR_MARKERS = "osD^vP*Xh<>"


def _finish_panels(fig, axes, ylabel, title, path, *, columns, below, bottom):
    """A row of panels finished alike: the y label on the first, one legend of the first panel's
    lines under the row (at most ``columns`` per line, ``below`` of the figure's height under its
    bottom edge, the panels kept above ``bottom``), the title, the file. Returns the figure."""
    axes[0][0].set_ylabel(ylabel)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), columns), fontsize=8,
               bbox_to_anchor=(0.5, -below))
    fig.suptitle(title)
    fig.tight_layout(rect=(0, bottom, 1, 1))
    _save(fig, path)
    return fig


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
    return _finish_panels(fig, axes, "share of the gap closed (0 random, 1 oracle)", title, path,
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
    return _finish_panels(fig, axes, "p_s (%), scoring draw", title, path, columns=6, below=0.0,
                          bottom=0.12)
