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


def _recorded(states, flying, steps):
    """A :class:`SimulationResult` of one recorded run (``states[T+1, N, 3]``)."""
    n = states.shape[1]
    return SimulationResult(
        success=np.array([False]), violations=np.array([0]), arrived=np.zeros((1, n), bool),
        arrival_time=np.full((1, n), np.nan), timeout=np.array([False]),
        min_distance=np.array([np.inf]), steps=np.array([steps]), vehicle_steps=np.array([0]),
        states=states[None], flying=flying[None])


def _straight_run(y0, T=6, land=None):
    """Three vehicles along +x from x = -6 m at 1 m per step, at heights ``y0``; vehicle k stops
    flying (and stays put) from step ``land[k]``."""
    land = land or {}
    states = np.zeros((T + 1, 3, 3))
    flying = np.ones((T + 1, 3), dtype=bool)
    for k, y in enumerate(y0):
        stop = land.get(k, T + 1)
        states[:, k, 0] = -6.0 + np.minimum(np.arange(T + 1), stop)
        states[:, k, 1] = y
        flying[stop:, k] = False
    return states, flying


def test_snapshots_draw_one_arrow_and_one_danger_circle_per_flying_vehicle(tmp_path,
                                                                           saved_figures):
    goals = np.array([[0.0, -3.0], [2.0, 0.0], [-3.0, 8.0]])
    learned = _straight_run([-4.0, 0.0, 4.0], land={2: 3})
    random = _straight_run([-7.0, 1.0, 5.0])
    convoy = _straight_run([-2.0, 0.0, 2.0])
    path = tmp_path / "snapshots.png"
    figures.snapshots([("learned", _recorded(*learned, 6)), ("random", _recorded(*random, 6))],
                      goals, SimulationParams(speed=6.0, danger_radius=4.0, dt=0.5), path,
                      "v6_r4, N = 3", n_times=4,
                      convoy=("random, timeout", _recorded(*convoy, 6), goals[:2]))
    fig = only(saved_figures)
    assert is_png(path)
    assert fig.get_suptitle() == "v6_r4, N = 3"
    # two rows of four times, and the convoy's single panel (its other three removed)
    assert len(fig.axes) == 2 * 4 + 1
    times = [0, 2, 4, 6]
    # starts and goals within 8 m, plus R_c = 4 m and one turning radius of 6 m: 18 -> 20 m
    for i, (label, (states, flying)) in enumerate((("learned", learned), ("random", random))):
        row = fig.axes[4 * i:4 * i + 4]
        assert [ax.get_title() for ax in row] == [f"{label}: t = {0.5 * t:.1f} s" for t in times]
        assert [ax.get_ylabel() for ax in row] == ["y (m)", "", "", ""]
        for ax, t in zip(row, times):
            assert ax.get_xlim() == (-20.0, 20.0) and ax.get_ylim() == (-20.0, 20.0)
            assert ax.get_xlabel() == "x (m)"
            up = flying[t]
            assert len(arrows(ax)) == len(circles(ax)) == up.sum()
            np.testing.assert_allclose(sorted_points([c.center for c in circles(ax)]),
                                       sorted_points(states[t, up, :2]))
            assert {c.radius for c in circles(ax)} == {4.0}
            np.testing.assert_allclose(points(lines_with_marker(ax, "o")),
                                       sorted_points(states[t, up, :2]))
            np.testing.assert_allclose(points(lines_with_marker(ax, "*")), sorted_points(goals))
            # a thin trail per vehicle, flying or not: its path up to t
            trails = [line for line in ax.get_lines() if line.get_linewidth() == 0.8]
            assert len(trails) == 3
            for k, trail in enumerate(trails):
                np.testing.assert_allclose(trail.get_xydata(), states[:t + 1, k, :2])
    assert [len(circles(ax)) for ax in fig.axes[:8]] == [3, 3, 2, 2, 3, 3, 3, 3]
    last = fig.axes[-1]
    assert last.get_title() == "random, timeout: t = 3.0 s (timeout)"
    assert len(arrows(last)) == len(circles(last)) == 3
    np.testing.assert_allclose(sorted_points([c.center for c in circles(last)]),
                               sorted_points(convoy[0][6, :, :2]))
    np.testing.assert_allclose(points(lines_with_marker(last, "*")), sorted_points(goals[:2]))


def test_snapshots_without_convoy_have_one_row_per_start_set(tmp_path, saved_figures):
    goals = np.array([[0.0, -3.0], [2.0, 0.0], [-3.0, 3.0]])
    run = _straight_run([-4.0, 0.0, 4.0])
    figures.snapshots([("learned", _recorded(*run, 6))], goals,
                      SimulationParams(speed=6.0, danger_radius=4.0, max_turn_rate=3.0, dt=0.5),
                      tmp_path / "s.png", "t", n_times=3)
    fig = only(saved_figures)
    assert [ax.get_title() for ax in fig.axes] == ["learned: t = 0.0 s", "learned: t = 1.5 s",
                                                   "learned: t = 3.0 s"]
    # 6 m + R_c + one turning radius (v / w_max = 2 m) = 12 m, up to the next 5 m: 15 m
    assert {ax.get_xlim() for ax in fig.axes} == {(-15.0, 15.0)}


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
