"""Figures and report tables: which run is drawn, the exact value slices, the side-by-side table,
and what every figure of the report shows (panels, limits, labels, vehicles, lines, legends)."""

import matplotlib.colors as mcolors
import numpy as np
import pandas as pd
import pytest

from _figures import (arrows, circles, is_png, legend_labels, lines_with_marker, only, plain_texts,
                      points, sorted_points)
from safeinit.report import figures
from safeinit.sim.simulator import SimulationParams
from safeinit.report.tables import paper_layout_markdown, side_by_side
from safeinit.reach.value_grid import ValueGrid
from safeinit.sim.simulator import SimulationResult


def _runs(outcomes):
    """A runs dict from ``(learned (success, violations), random (success, violations))`` per run;
    candidate 0 is the learned choice, candidate 1 the random one."""
    success = np.array([[lo[0], ro[0]] for lo, ro in outcomes], dtype=bool)
    violations = np.array([[lo[1], ro[1]] for lo, ro in outcomes])
    n = len(outcomes)
    return {"success": success, "violations": violations,
            "learned_choice": np.zeros(n, dtype=int), "random_choice": np.ones(n, dtype=int)}


OK, VIOL, TIMEOUT = (True, 0), (False, 2), (False, 0)


def test_showcase_prefers_learned_ok_and_random_violation_then_falls_back():
    runs = _runs([(OK, OK), (OK, TIMEOUT), (VIOL, VIOL), (OK, VIOL), (TIMEOUT, OK), (OK, VIOL)])
    assert figures.showcase_runs(runs, 2) == [3, 5]
    # then random violating whatever learned did, then learned ok / random failed otherwise
    assert figures.showcase_runs(runs, 10) == [3, 5, 2, 1, 0, 4]
    assert figures.showcase_runs(runs, 1, random_failure="timeout") == [1]
    assert figures.showcase_runs(runs, 3, random_failure="any") == [1, 3, 5]
    with pytest.raises(ValueError, match="random_failure"):
        figures.showcase_runs(runs, 1, random_failure="crash")


def test_timeout_runs_are_failures_without_violation():
    runs = _runs([(OK, TIMEOUT), (OK, VIOL), (OK, OK), (VIOL, TIMEOUT)])
    assert figures.timeout_runs(runs, "random") == [0, 3]
    assert figures.timeout_runs(runs, "learned") == []
    assert figures.outcome_text(False, 0) == "timeout"
    assert figures.outcome_text(False, 1) == "1 violation"
    assert figures.outcome_text(True, 0) == "ok"


def _grid(n_psi=8):
    x = np.linspace(-2.0, 2.0, 3)
    psi = -np.pi + 2 * np.pi * np.arange(n_psi) / n_psi
    values = np.broadcast_to(np.arange(n_psi, dtype=float), (3, 3, n_psi)).copy()
    return ValueGrid(x=x, y=x.copy(), psi=psi, values=values, gradient=np.zeros((3, 3, n_psi, 3)))


def test_value_slice_is_exact_at_nodes_linear_between_and_periodic():
    grid = _grid()
    step = 2 * np.pi / 8
    assert np.allclose(figures.value_slice(grid, -np.pi), 0.0)
    assert np.allclose(figures.value_slice(grid, 0.0), 4.0)  # node 4 is psi = 0
    assert np.allclose(figures.value_slice(grid, 0.5 * step), 4.5)
    assert np.allclose(figures.value_slice(grid, np.pi - 0.5 * step), 3.5)  # between 7 and 0
    assert np.allclose(figures.value_slice(grid, np.pi), 0.0)  # pi is -pi


def test_arena_limit_holds_every_point_and_rounds_up():
    assert figures.arena_limit(np.array([[3.0, -12.0, 0.5]]), np.array([[1.0, 2.0]])) == 15.0
    assert figures.arena_limit(np.array([[3.0, -12.0]]), margin=5.0) == 20.0


def test_side_by_side_puts_the_paper_beside_ours_where_it_has_the_cell():
    layout = pd.DataFrame({"N": ["3", "4", "4"], "strategy": ["Learned", "Learned", "Random"],
                           "N_fixed=0 p_s": ["95.0", "65.0", "70.0"],
                           "N_fixed=0 N_col": ["0.083", "1.163", "1.538"],
                           "N_fixed=4 p_s": ["-", "-", "-"]})
    paper = pd.DataFrame({"setting": ["v6_r4", "v6_r4"], "n_vehicles": [4, 4], "n_fixed": [0, 0],
                          "strategy": ["learned", "random"], "p_s": [92.0, 75.5],
                          "N_col": [0.425, 1.58]})
    table = side_by_side(layout, paper, "v6_r4")
    assert list(table["N_fixed=0 p_s"]) == ["95.0", "65.0 / 92", "70.0 / 75.5"]
    assert list(table["N_fixed=0 N_col"]) == ["0.083", "1.163 / 0.425", "1.538 / 1.58"]
    assert list(table["N_fixed=4 p_s"]) == ["-", "-", "-"]
    assert list(side_by_side(layout, paper, "v5_r5")["N_fixed=0 p_s"]) == ["95.0", "65.0", "70.0"]
    # violations per run, the pipeline's column, stands beside the paper's printed N_col
    per_run = layout.rename(columns={"N_fixed=0 N_col": "N_fixed=0 N_col_per_run"})
    assert list(side_by_side(per_run, paper, "v6_r4")["N_fixed=0 N_col_per_run"]) == [
        "0.083", "1.163 / 0.425", "1.538 / 1.58"]
    markdown = paper_layout_markdown(per_run, paper, "v6_r4").splitlines()
    assert markdown[0] == "| N | strategy | N_fixed=0 p_s | N_fixed=0 N_col_per_run | N_fixed=4 p_s |"
    assert markdown[3] == "| 4 | Learned | 65.0 / 92 | 1.163 / 0.425 | - |"


def _ring_grid():
    """``V = |(x, y)| - 1 - k / 4`` on psi node ``k`` of 8 (node 4 is psi = 0: ``V = r - 2``)."""
    x = np.linspace(-5.0, 5.0, 11)
    psi = -np.pi + 2 * np.pi * np.arange(8) / 8
    r = np.hypot(*np.meshgrid(x, x, indexing="ij"))
    values = r[:, :, None] - 1.0 - 0.25 * np.arange(8)
    return ValueGrid(x=x, y=x.copy(), psi=psi, values=values, gradient=np.zeros((11, 11, 8, 3)),
                     metadata={"speed": 6.0, "danger_radius": 4.0})


def test_value_grid_slices_shows_each_heading_with_its_contours(tmp_path, saved_figures):
    grid = _ring_grid()
    path = tmp_path / "value_grid.png"
    figures.value_grid_slices(grid, path, threshold=1.5)
    fig = only(saved_figures)
    assert is_png(path)
    *panels, colorbar = fig.axes
    assert len(panels) == len(figures.SLICE_HEADINGS) == 4
    assert [ax.get_title() for ax in panels] == [
        "relative heading $\\psi = 0$", "relative heading $\\psi = \\pi/2$",
        "relative heading $\\psi = \\pi$", "relative heading $\\psi = -\\pi/2$"]
    assert fig.get_suptitle() == ("Pairwise value of car j relative to car i, v = 6 m/s, "
                                  "R_c = 4 m")
    assert [ax.get_xlabel() for ax in panels] == ["x (m, ahead of car i)"] * 4
    assert [ax.get_ylabel() for ax in panels] == ["y (m, left of car i)", "", "", ""]
    assert colorbar.get_ylabel() == "V (m): solid V = 0 (unsafe inside), dashed V = 1.5"
    for ax, (psi, _) in zip(panels, figures.SLICE_HEADINGS):
        mesh, solid, dashed = ax.collections
        # the slice itself, x along the horizontal axis, on the fixed colour scale
        np.testing.assert_allclose(np.ravel(mesh.get_array()),
                                   figures.value_slice(grid, psi).T.ravel())
        assert (mesh.norm.vmin, mesh.norm.vmax) == (-10, 10) and mesh.get_cmap().name == "RdBu"
        assert list(solid.levels) == [0.0] and list(dashed.levels) == [1.5]
        assert ax.get_xlim()[0] <= -5.0 and ax.get_xlim()[1] >= 5.0
        assert ax.get_ylim()[0] <= -5.0 and ax.get_ylim()[1] >= 5.0
    # psi = 0 is node 4, V = r - 2: the unsafe set's boundary is the circle of radius 2
    ring = np.concatenate([p.vertices for p in panels[0].collections[1].get_paths()])
    assert len(ring) > 8
    np.testing.assert_allclose(np.hypot(ring[:, 0], ring[:, 1]), 2.0, atol=0.15)


def test_value_grid_slices_takes_other_headings_and_threshold(tmp_path, saved_figures):
    figures.value_grid_slices(_ring_grid(), tmp_path / "v.png", threshold=3.0,
                              headings=((0.0, "0"), (np.pi / 4, "\\pi/4")))
    fig = only(saved_figures)
    assert len(fig.axes) == 2 + 1  # two panels and the colour bar
    assert [ax.get_title() for ax in fig.axes[:2]] == ["relative heading $\\psi = 0$",
                                                       "relative heading $\\psi = \\pi/4$"]
    assert [list(c.levels) for c in fig.axes[0].collections[1:]] == [[0.0], [3.0]]
    assert fig.axes[-1].get_ylabel().endswith("dashed V = 3")


def _starts_runs():
    """Two runs of three vehicles and two candidates (learned 0, random 1); the farthest point is
    x = -9 m: arena half-width 9 + 4 m rounded up to 15 m."""
    rng = np.random.default_rng(0)
    runs = _runs([(OK, VIOL), (OK, TIMEOUT)])
    runs["candidates"] = np.concatenate([rng.uniform(-8, 8, size=(2, 2, 3, 2)),
                                         rng.uniform(-np.pi, np.pi, size=(2, 2, 3, 1))], axis=-1)
    runs["candidates"][0, 0, 0, 0] = -9.0
    runs["goals"] = rng.uniform(-8, 8, size=(2, 3, 2))
    return runs


def test_chosen_starts_draws_both_choices_of_every_run(tmp_path, saved_figures):
    runs = _starts_runs()
    path = tmp_path / "starts.png"
    figures.chosen_starts(runs, [1, 0], path, "v6_r4 (v = 6 m/s, R_c = 4 m)", n_fixed=2)
    fig = only(saved_figures)
    assert is_png(path)
    assert len(fig.axes) == 2
    assert fig.get_suptitle() == "Chosen starts, v6_r4 (v = 6 m/s, R_c = 4 m), N = 3, N_fixed = 2"
    assert [ax.get_title() for ax in fig.axes] == ["run 1: learned ok, random timeout",
                                                   "run 0: learned ok, random 2 violations"]
    for ax, r in zip(fig.axes, [1, 0]):
        assert ax.get_xlim() == (-15.0, 15.0) and ax.get_ylim() == (-15.0, 15.0)
        assert (ax.get_xlabel(), ax.get_ylabel()) == ("x (m)", "y (m)")
        learned, random = runs["candidates"][r, 0], runs["candidates"][r, 1]
        # one arrow per vehicle and choice, its head 3 m ahead of the vehicle along its heading
        tips = [s[:2] + 3.0 * np.array([np.cos(s[2]), np.sin(s[2])]) for s in (*learned, *random)]
        assert len(arrows(ax)) == 2 * 3
        np.testing.assert_allclose(sorted_points([a.xy for a in arrows(ax)]), sorted_points(tips))
        # learned: blue circles and solid shafts; random: red squares and dashed shafts
        for starts, style in ((learned, figures.LEARNED_STYLE), (random, figures.RANDOM_STYLE)):
            colour = mcolors.to_rgba(style["color"])
            marks = [m for m in lines_with_marker(ax, style["marker"])
                     if mcolors.to_rgba(m.get_color()) == colour]
            np.testing.assert_allclose(points(marks), sorted_points(starts[:, :2]))
            shafts = [line for line in ax.get_lines() if len(line.get_xdata()) == 2
                      and mcolors.to_rgba(line.get_color()) == colour]
            assert len(shafts) == 3
            assert {line.get_linestyle() for line in shafts} == {style["linestyle"]}
        goals = lines_with_marker(ax, "*")
        assert len(goals) == 1
        np.testing.assert_allclose(points(goals), sorted_points(runs["goals"][r]))
        # vehicle numbers beside both starts and beside the goal
        assert sorted(plain_texts(ax)) == ["1"] * 3 + ["2"] * 3 + ["3"] * 3
    assert legend_labels(fig.axes[0].get_legend()) == ["learned choice", "random choice", "goals"]
    assert fig.axes[1].get_legend() is None


def _number_boxes(ax):
    """The display boxes of the vehicle numbers of ``ax`` and of what they must not cover: every
    marker, points along every arrow shaft, every arrow head."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.text import Annotation

    renderer = FigureCanvasAgg(ax.figure).get_renderer()  # (the closed figure lost its canvas)
    numbers = [t.get_window_extent(renderer) for t in ax.texts
               if isinstance(t, Annotation) and t.arrow_patch is None]
    heads = [t.arrow_patch.get_window_extent(renderer) for t in arrows(ax)]
    spots = []
    for line in ax.get_lines():
        xy = ax.transData.transform(line.get_xydata())
        if len(xy) == 2 and line.get_marker() in ("None", ""):
            xy = xy[0] + np.linspace(0, 1, 9)[:, None] * (xy[1] - xy[0])
        spots += list(xy)
    return numbers, heads, np.array(spots)


def test_chosen_starts_numbers_cover_no_marker_arrow_or_other_number(tmp_path, saved_figures):
    # crowded runs: four vehicles within 6 m, two candidates, goals near the starts
    rng = np.random.default_rng(3)
    runs = _runs([(OK, VIOL), (OK, TIMEOUT), (TIMEOUT, OK)])
    runs["candidates"] = np.concatenate([rng.uniform(-6, 6, size=(3, 2, 4, 2)),
                                         rng.uniform(-np.pi, np.pi, size=(3, 2, 4, 1))], axis=-1)
    runs["goals"] = rng.uniform(-6, 6, size=(3, 4, 2))
    fig = figures.chosen_starts(runs, [0, 1, 2], tmp_path / "starts.png", "v6_r4", arena=15.0)
    assert fig is only(saved_figures)
    for ax in fig.axes:
        assert ax.get_xlim() == (-15.0, 15.0)
        numbers, heads, spots = _number_boxes(ax)
        assert len(numbers) == 3 * 4
        for k, box in enumerate(numbers):
            assert not any(box.overlaps(h) for h in heads)
            assert not ((spots[:, 0] >= box.x0) & (spots[:, 0] <= box.x1)
                        & (spots[:, 1] >= box.y0) & (spots[:, 1] <= box.y1)).any()
            assert not any(box.overlaps(other) for other in numbers[k + 1:])


def _recorded(states, flying, steps, violations=0):
    """A :class:`SimulationResult` of one recorded run (``states[T+1, N, 3]``)."""
    n = states.shape[1]
    return SimulationResult(
        success=np.array([False]), violations=np.array([violations]),
        arrived=np.zeros((1, n), bool), arrival_time=np.full((1, n), np.nan),
        timeout=np.array([False]), min_distance=np.array([np.inf]), steps=np.array([steps]),
        vehicle_steps=np.array([0]), states=states[None], flying=flying[None])


def _straight_run(y0, T=6, land=None, end=None):
    """Three vehicles along +x from x = -6 m at 1 m per step, at heights ``y0``; vehicle k stops
    flying (and stays put) from step ``land[k]``; with ``end``, the run ends at that step (every
    vehicle put down, the states kept from then on, as the simulator records them)."""
    land = dict(land or {})
    if end is not None:
        land = {k: min(land.get(k, end), end) for k in range(len(y0))}
    states = np.zeros((T + 1, 3, 3))
    flying = np.ones((T + 1, 3), dtype=bool)
    for k, y in enumerate(y0):
        stop = land.get(k, T + 1)
        states[:, k, 0] = -6.0 + np.minimum(np.arange(T + 1), stop)
        states[:, k, 1] = y
        flying[stop:, k] = False
    return states, flying


SIM = SimulationParams(speed=6.0, danger_radius=4.0, dt=0.5)
GOALS = np.array([[0.0, -3.0], [2.0, 0.0], [-3.0, 8.0]])
# R_c = 4 m and vehicles 4 m apart: a violation at every step both fly.
# learned: 0-1 at steps 0..6 (7), 1-2 at steps 0..2 (vehicle 3 lands at step 3): 10 violations
LEARNED = _straight_run([-4.0, 0.0, 4.0], land={2: 3})
# random, ended at step 4 (nobody flying from then on): 2-3 at steps 0..3: 4 violations
RANDOM = _straight_run([-7.0, 1.0, 5.0], end=4)
# the convoy, another run: 1-2 (2 m) and 2-3 (2 m) and 1-3 (4 m) at steps 0..6: 21 violations
CONVOY = _straight_run([-2.0, 0.0, 2.0])
CONVOY_GOALS = np.array([[6.0, -2.0], [6.0, 0.0], [6.0, 2.0]])


def _snapshot_rows(fixed_mask=None):
    return [figures.Replay("learned", _recorded(*LEARNED, 6, violations=10), GOALS, fixed_mask),
            figures.Replay("random", _recorded(*RANDOM, 4, violations=4), GOALS, fixed_mask)]


def _inside(ax):
    """Every trail point and danger circle of ``ax`` lies within its axis limits."""
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    xy = np.concatenate([line.get_xydata() for line in ax.get_lines()])
    inside = ((xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)).all()
    return inside and all(x0 <= c.center[0] - c.radius and c.center[0] + c.radius <= x1
                          and y0 <= c.center[1] - c.radius and c.center[1] + c.radius <= y1
                          for c in circles(ax))


def test_snapshots_draw_both_rows_at_the_same_times_with_every_violation(tmp_path,
                                                                         saved_figures):
    path = tmp_path / "snapshots.png"
    convoy = figures.Replay("run 7, random choice", _recorded(*CONVOY, 6, violations=21),
                            CONVOY_GOALS)
    returned = figures.snapshots(_snapshot_rows(), SIM, path, "v6_r4, N = 3", n_times=4,
                                 convoy=convoy)
    fig = only(saved_figures)
    assert returned is fig and is_png(path)
    assert fig.get_suptitle() == "v6_r4, N = 3"
    # two rows of four times, and the convoy's single panel (its other three removed)
    assert len(fig.axes) == 2 * 4 + 1
    times = [0, 2, 4, 6]  # both rows: 0 to the longer row's end (6 steps), dt = 0.5 s
    # the arena holds every trajectory and goal (starts at x = -6 m, the convoy's goals at x = 6 m,
    # heights to 8 m) plus R_c = 4 m: 12 m, up to the next 5 m
    for i, (label, (states, flying), count) in enumerate((("learned", LEARNED, 10),
                                                          ("random", RANDOM, 4))):
        row = fig.axes[4 * i:4 * i + 4]
        titles = [f"{label}: t = {0.5 * t:.1f} s" for t in times]
        titles[-1] += f"; {count} violations marked"
        assert [ax.get_title() for ax in row] == titles
        assert [ax.get_ylabel() for ax in row] == ["y (m)", "", "", ""]
        events = figures.violation_events(states, flying, 6 if label == "learned" else 4, 4.0)
        assert len(events) == count
        for ax, t in zip(row, times):
            assert ax.get_xlim() == (-15.0, 15.0) and ax.get_ylim() == (-15.0, 15.0)
            assert _inside(ax)
            up = flying[t]
            assert len(arrows(ax)) == len(circles(ax)) == up.sum()
            np.testing.assert_allclose(sorted_points([c.center for c in circles(ax)]),
                                       sorted_points(states[t, up, :2]))
            assert {c.radius for c in circles(ax)} <= {4.0}
            np.testing.assert_allclose(points(lines_with_marker(ax, "o")),
                                       sorted_points(states[t, up, :2]))
            np.testing.assert_allclose(points(lines_with_marker(ax, "*")), sorted_points(GOALS))
            # a thin trail per vehicle, flying or not: its path up to t
            trails = [line for line in ax.get_lines() if line.get_linewidth() == 0.8]
            assert len(trails) == 3
            for k, trail in enumerate(trails):
                np.testing.assert_allclose(trail.get_xydata(), states[:t + 1, k, :2])
            # an X at the midpoint of every violation so far
            marks = lines_with_marker(ax, "X")
            seen = events[events[:, 0] <= t]
            assert sum(len(m.get_xdata()) for m in marks) == len(seen)
            if len(seen):
                np.testing.assert_allclose(points(marks), sorted_points(seen[:, 3:5]))
        # the row's last panel names every episode: pair and time span
        assert sorted(plain_texts(row[-1])) == sorted(
            {"learned": ["1-2, 0.0-3.0 s", "2-3, 0.0-1.0 s"], "random": ["2-3, 0.0-1.5 s"]}[label])
    assert [len(circles(ax)) for ax in fig.axes[:8]] == [3, 3, 2, 2, 3, 3, 0, 0]
    last = fig.axes[-1]
    assert last.get_title(loc="left") == ("run 7, random choice (another run): the whole run to "
                                          "t = 3.0 s, timeout; 21 violations marked")
    assert last.get_title() == ""
    assert last.get_xlim() == (-15.0, 15.0) and _inside(last)
    assert len(arrows(last)) == len(circles(last)) == 3
    assert sum(len(m.get_xdata()) for m in lines_with_marker(last, "X")) == 21
    np.testing.assert_allclose(points(lines_with_marker(last, "*")), sorted_points(CONVOY_GOALS))
    legend, = fig.legends
    assert legend_labels(legend) == [
        "vehicle 1", "vehicle 2", "vehicle 3", "vehicle, arrow along its heading", "trail",
        "danger circle, R_c = 4 m", "goal", "violation (pair within R_c)"]


def test_a_convoy_that_flies_off_the_arena_gets_its_own_named_one(tmp_path, saved_figures):
    far = _straight_run([-2.0, 0.0, 2.0], T=40)  # x from -6 m to 34 m
    convoy = figures.Replay("run 2, random choice", _recorded(*far, 40, violations=3 * 41), GOALS)
    fig = figures.snapshots(_snapshot_rows(), SIM, tmp_path / "s.png", "t", n_times=2,
                            convoy=convoy, arena=15.0)
    *rows, last = fig.axes
    assert {ax.get_xlim() for ax in rows} == {(-15.0, 15.0)}
    assert last.get_xlim() == last.get_ylim() == (-40.0, 40.0) and _inside(last)  # 34 + 4 m
    assert last.get_title(loc="left").endswith("; 123 violations marked; its own arena, +-40 m")


def test_snapshots_draw_fixed_vehicles_with_a_square_and_say_so(tmp_path, saved_figures):
    fixed = np.array([True, False, False])
    figures.snapshots(_snapshot_rows(fixed), SIM, tmp_path / "s.png", "t", n_times=3, arena=25.0)
    fig = only(saved_figures)
    assert len(fig.axes) == 2 * 3
    for ax in fig.axes:
        assert ax.get_xlim() == (-25.0, 25.0) and ax.get_ylim() == (-25.0, 25.0)
    for ax, (states, flying), t in zip(fig.axes, [LEARNED] * 3 + [RANDOM] * 3, [0, 3, 6] * 2):
        up = flying[t]
        np.testing.assert_allclose(points(lines_with_marker(ax, "s")),
                                   sorted_points(states[t, up & fixed, :2]))
        np.testing.assert_allclose(points(lines_with_marker(ax, "o")),
                                   sorted_points(states[t, up & ~fixed, :2]))
    assert legend_labels(fig.legends[0])[-1] == "fixed vehicle (start given, not chosen)"


def test_snapshots_refuse_a_run_whose_violations_the_states_do_not_show(tmp_path):
    rows = [figures.Replay("learned", _recorded(*LEARNED, 6, violations=9), GOALS)]
    with pytest.raises(ValueError, match="learned: 10 violations in the recorded states, the run "
                                         "counted 9"):
        figures.snapshots(rows, SIM, tmp_path / "s.png", "t")
    assert not (tmp_path / "s.png").exists()


def test_violation_events_count_as_the_simulator_does(small_value_grid):
    from safeinit.sim.simulator import simulate

    # four vehicles crossing through the centre from the four sides: the controller cannot keep
    # every pair apart, so the run has violations
    starts = np.array([[[-14.0, 0.5, 0.0], [14.0, -0.5, np.pi], [0.5, -14.0, np.pi / 2],
                        [-0.5, 14.0, -np.pi / 2]]])
    goals = -starts[..., :2]
    sim = SimulationParams(speed=6.0, danger_radius=4.0, max_turn_rate=1.0, dt=0.1)
    result = simulate(starts, goals, small_value_grid, sim, record=True)
    assert result.violations[0] > 0
    events = figures.violation_events(result.states[0], result.flying[0], int(result.steps[0]), 4.0)
    assert len(events) == result.violations[0]
    assert (events[:, 1] < events[:, 2]).all() and (np.diff(events[:, 0]) >= 0).all()
    episodes = figures.violation_episodes(events)
    assert sum(last - first + 1 for _, _, first, last, _, _ in episodes) == len(events)


def test_violation_episodes_split_a_pair_at_a_gap():
    events = np.array([[2, 0, 1, 0.0, 0.0], [3, 0, 1, 1.0, 0.0], [5, 0, 1, 2.0, 0.0],
                       [3, 1, 2, 4.0, 4.0]], dtype=float)
    episodes = figures.violation_episodes(events)
    assert [e[:4] for e in episodes] == [(0, 1, 2, 3), (1, 2, 3, 3), (0, 1, 5, 5)]
    assert [figures.episode_text(e, 0.5) for e in episodes] == [
        "1-2, 1.0-1.5 s", "2-3, 1.5 s", "1-2, 2.5 s"]


def _report(kind, auc, fpr, tpr):
    return {"kind": kind, "validation": {"auc": auc}, "validation_roc": {"fpr": fpr, "tpr": tpr}}


def test_roc_curves_draw_one_curve_per_model_and_the_diagonal(tmp_path, saved_figures):
    reports = [_report("mlp", 0.8125, [0.0, 0.1, 0.5, 1.0], [0.0, 0.6, 0.9, 1.0]),
               _report("logistic", 0.7, [0.0, 0.3, 1.0], [0.0, 0.5, 1.0])]
    path = tmp_path / "roc.png"
    figures.roc_curves(reports, path, "v6_r4, N = 4")
    ax, = only(saved_figures).axes
    assert is_png(path)
    assert ax.get_title() == "v6_r4, N = 4"
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("false positive rate", "true positive rate")
    mlp, logistic, diagonal = ax.get_lines()
    np.testing.assert_allclose(mlp.get_xydata(), [[0, 0], [0.1, 0.6], [0.5, 0.9], [1, 1]])
    np.testing.assert_allclose(logistic.get_xydata(), [[0, 0], [0.3, 0.5], [1, 1]])
    np.testing.assert_allclose(diagonal.get_xydata(), [[0, 0], [1, 1]])
    assert diagonal.get_linestyle() == ":"
    assert legend_labels(ax.get_legend()) == ["mlp (AUC 0.812)", "logistic (AUC 0.700)"]



def test_roc_curves_put_the_selectors_beside_the_models(tmp_path, saved_figures):
    reports = [_report("mlp", 0.8125, [0.0, 0.1, 0.5, 1.0], [0.0, 0.6, 0.9, 1.0])]
    selectors = [{"selector": "set_net", "validation": {"auc": 0.75},
                  "within_scene": {"within_scene_auc": 0.625},
                  "validation_roc": {"fpr": [0.0, 0.4, 1.0], "tpr": [0.0, 0.7, 1.0]}},
                 {"selector": "paper_mlp", "validation": {"auc": 0.7},
                  "validation_roc": {"fpr": [0.0, 1.0], "tpr": [0.0, 1.0]}}]
    fig = figures.roc_curves(reports, tmp_path / "roc.png", "v6_r4 N=4", selectors)
    assert fig is only(saved_figures)
    models, chosen = fig.axes
    assert fig.get_suptitle() == "v6_r4 N=4"
    assert [ax.get_title() for ax in fig.axes] == ["models, validation split",
                                                   "selectors, held-out validation"]
    assert [ax.get_ylabel() for ax in fig.axes] == ["true positive rate", ""]
    for ax in fig.axes:
        assert ax.get_xlim() == (0.0, 1.0) and ax.get_ylim() == (0.0, 1.0)
    assert legend_labels(models.get_legend()) == ["mlp (AUC 0.812)"]
    assert legend_labels(chosen.get_legend()) == ["set_net (AUC 0.750, within-scene 0.625)",
                                                  "paper_mlp (AUC 0.700)"]
    set_net, paper_mlp, diagonal = chosen.get_lines()
    np.testing.assert_allclose(set_net.get_xydata(), [[0, 0], [0.4, 0.7], [1, 1]])
    np.testing.assert_allclose(diagonal.get_xydata(), [[0, 0], [1, 1]])

STRATEGIES = ("learned", "random", "expected_random", "oracle")


def _long_cells():
    cells = pd.DataFrame({"n_vehicles": [3, 3, 4], "n_fixed": [0, 1, 0]})
    for s, strategy in enumerate(STRATEGIES):
        mid = np.array([60.0, 50.0, 40.0]) + 10 * s
        cells[f"{strategy}_p_s"] = mid
        cells[f"{strategy}_p_s_low"] = mid - 5 - s
        cells[f"{strategy}_p_s_high"] = mid + 3
    return cells


def test_success_by_cell_draws_four_bars_per_cell_with_their_intervals(tmp_path, saved_figures):
    from matplotlib.container import BarContainer

    cells = _long_cells()
    path = tmp_path / "success.png"
    figures.success_by_cell(cells, path, "v6_r4")
    ax, = only(saved_figures).axes
    assert is_png(path)
    assert ax.get_title() == "v6_r4"
    assert ax.get_ylim() == (0.0, 105.0)
    assert ax.get_xlabel() == "cell: number of vehicles N, fixed vehicles N_fixed"
    assert ax.get_ylabel() == "success rate p_s (%)"
    assert [t.get_text() for t in ax.get_xticklabels()] == ["N=3\nfix 0", "N=3\nfix 1",
                                                             "N=4\nfix 0"]
    assert len(ax.patches) == 4 * 3
    bars = [c for c in ax.containers if isinstance(c, BarContainer)]
    assert len(bars) == 4
    colours = [figures.LEARNED_STYLE["color"], figures.RANDOM_STYLE["color"], "lightsalmon", "0.6"]
    for s, (container, strategy, colour) in enumerate(zip(bars, STRATEGIES, colours)):
        rects = container.patches
        np.testing.assert_allclose([r.get_height() for r in rects], cells[f"{strategy}_p_s"])
        np.testing.assert_allclose([r.get_x() + r.get_width() / 2 for r in rects],
                                   np.arange(3) + (s - 1.5) * 0.2)
        assert {r.get_facecolor() for r in rects} == {mcolors.to_rgba(colour)}
        segments = container.errorbar.lines[2][0].get_segments()
        np.testing.assert_allclose([seg[:, 1] for seg in segments],
                                   cells[[f"{strategy}_p_s_low", f"{strategy}_p_s_high"]])
    assert legend_labels(ax.get_legend()) == ["learned", "random", "expected random", "oracle"]


def _selector_table(gaps, cells):
    """``tables/<setting>_selectors.csv`` as read back: the cells in shuffled order, then the
    pooled ``all`` rows (strings in the key columns)."""
    rows = [{"selector": name, "n_vehicles": str(n), "n_fixed": str(f), "gap_closed": g}
            for name, values in gaps.items() for (n, f), g in zip(cells, values)]
    rows += [{"selector": name, "n_vehicles": "all", "n_fixed": "all", "gap_closed": 0.5}
             for name in gaps]
    return pd.DataFrame(rows)


def test_selector_closure_draws_one_line_per_selector_in_every_setting(tmp_path,
                                                                        saved_figures):
    cells = [(4, 0), (3, 1), (3, 0)]  # drawn sorted: (3, 0), (3, 1), (4, 0)
    tables = {"v6_r4": _selector_table({"mlp": [0.2, 0.5, 0.9], "set_net": [np.nan, 0.1, 1.2]},
                                       cells),
              "v5_r5": _selector_table({"mlp": [0.3, -0.2], "set_net": [0.4, 0.6]}, cells[1:])}
    path = tmp_path / "closure.png"
    figures.selector_closure(tables, path)
    fig = only(saved_figures)
    assert is_png(path)
    assert fig.get_suptitle() == "Share of the expected-random -> oracle gap closed per cell"
    assert len(fig.axes) == 2
    assert [ax.get_title() for ax in fig.axes] == ["v6_r4", "v5_r5"]
    assert [ax.get_ylabel() for ax in fig.axes] == [
        "share of the gap closed (0 random, 1 oracle)", ""]
    first, second = fig.axes
    assert [t.get_text() for t in first.get_xticklabels()] == ["N=3\nfix 0", "N=3\nfix 1",
                                                                "N=4\nfix 0"]
    assert [t.get_text() for t in second.get_xticklabels()] == ["N=3\nfix 0", "N=3\nfix 1"]
    for ax, expected in ((first, {"mlp": [0.9, 0.5, 0.2], "set_net": [1.2, 0.1, np.nan]}),
                         (second, {"mlp": [-0.2, 0.3], "set_net": [0.6, 0.4]})):
        lines = [line for line in ax.get_lines() if not line.get_label().startswith("_")]
        assert [line.get_label() for line in lines] == list(expected)
        for line, y in zip(lines, expected.values()):
            np.testing.assert_array_equal(line.get_xdata(), np.arange(len(y)))
            np.testing.assert_allclose(line.get_ydata(), y)  # NaN: no gap, a hole in the line
        references = [line for line in ax.get_lines() if line.get_label().startswith("_")]
        assert sorted(line.get_ydata()[0] for line in references) == [0.0, 1.0]
    legend, = fig.legends
    assert legend_labels(legend) == ["mlp", "set_net"]


def test_report_table_pages_scroll_sideways_and_keep_every_cell(tmp_path):
    from safeinit.report.tables import report_table_page

    columns = ["setting", "n_vehicles"] + [f"metric_{k}" for k in range(40)]
    table = pd.DataFrame([["v6_r4", "3"] + [f"{k}.5" for k in range(40)],
                          ["v6_r4", "all"] + ["<b>"] * 40], columns=columns)
    path = tmp_path / "cells.html"
    report_table_page("cells", table, "v6_r4", path)
    page = path.read_text()
    assert "<title>v6_r4: every cell (N, N_fixed), all strategies</title>" in page
    assert "tables/v6_r4_cells.csv" in page
    # the table inside a box that scrolls sideways
    assert ".scroll { overflow-x: auto;" in page
    assert page.index('<div class="scroll"><table>') < page.index("</table></div>")
    assert page.count("<th>") == len(columns) and page.count("<td>") == 2 * len(columns)
    assert "<td>39.5</td>" in page and "<td>&lt;b&gt;</td>" in page  # as written, escaped
    with pytest.raises(ValueError, match="no report page for table 'other'"):
        report_table_page("other", table, "v6_r4", tmp_path / "x.html")
    assert not (tmp_path / "x.html").exists()


def test_snapshot_showcase_replays_the_chosen_runs_with_their_fixed_vehicles(tmp_path,
                                                                               saved_figures,
                                                                               small_value_grid):
    from safeinit.report.showcase import snapshot_fixed_count, snapshot_showcase

    # three runs of four vehicles, two candidates each: a crossing through the centre (which
    # violates) and a spread-out set; vehicle 1 is fixed (the same start in both candidates)
    crossing = [[-14.0, 0.5, 0.0], [14.0, -0.5, np.pi], [0.5, -14.0, np.pi / 2],
                [-0.5, 14.0, -np.pi / 2]]
    spread = [[-14.0, 0.5, 0.0], [14.0, 12.0, np.pi], [12.0, -14.0, np.pi / 2],
              [-12.0, 14.0, -np.pi / 2]]
    runs = _runs([(OK, TIMEOUT), (OK, VIOL), (OK, TIMEOUT)])
    runs["candidates"] = np.array([[spread, crossing]] * 3)
    runs["goals"] = -np.array([[row[:2] for row in crossing]] * 3)
    runs["fixed_mask"] = np.array([[True, False, False, False]] * 3)
    sim = SimulationParams(speed=6.0, danger_radius=4.0, dt=0.1, t_max=20.0)
    show = snapshot_showcase(runs, small_value_grid, sim)
    assert show.run == 1 and show.outcome == "2 violations"  # learned ok, random violated
    assert [r.label for r in show.rows] == ["learned choice", "random choice"]
    for replay, choice in zip(show.rows, (0, 1)):
        np.testing.assert_allclose(replay.states[0], runs["candidates"][1, choice])
        assert list(replay.fixed()) == [True, False, False, False]
    assert show.convoy.label == "run 0, random choice"  # the first run whose random choice timed out
    assert snapshot_showcase(runs, small_value_grid, sim, convoy=False).convoy is None
    # the replays draw: their recorded violations are the simulator's count, each marked
    fig = figures.snapshots(show.rows, sim, tmp_path / "s.png", "t", n_times=2,
                            convoy=show.convoy)
    assert show.rows[1].result.violations[0] > 0  # the crossing does violate
    for replay, panel in ((show.rows[0], fig.axes[1]), (show.rows[1], fig.axes[3]),
                          (show.convoy, fig.axes[4])):
        marks = sum(len(m.get_xdata()) for m in lines_with_marker(panel, "X"))
        assert marks == replay.result.violations[0]
        assert _inside(panel)
    assert sum(len(m.get_xdata()) for m in lines_with_marker(fig.axes[0], "s")) == 1
    assert [snapshot_fixed_count(n) for n in (2, 3, 4, 5, 10)] == [1, 1, 2, 2, 5]
