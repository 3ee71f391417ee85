"""Figures and report tables: which run is drawn, the exact value slices, the side-by-side table."""

import numpy as np
import pandas as pd
import pytest

from safeinit.report import figures
from safeinit.report.tables import paper_layout_markdown, side_by_side
from safeinit.reach.value_grid import ValueGrid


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


def test_chosen_starts_writes_a_png(tmp_path):
    rng = np.random.default_rng(0)
    runs = _runs([(OK, VIOL), (OK, TIMEOUT)])
    runs["candidates"] = rng.uniform(-10, 10, size=(2, 2, 3, 3))
    runs["goals"] = rng.uniform(-10, 10, size=(2, 3, 2))
    path = tmp_path / "starts.png"
    figures.chosen_starts(runs, [0, 1], path, "v6_r4 (v = 6 m/s, R_c = 4 m)")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_snapshots_writes_a_png_framed_by_the_simulation_params(tmp_path):
    from types import SimpleNamespace

    from safeinit.sim.simulator import SimulationParams

    rng = np.random.default_rng(0)
    steps = 5
    states = np.cumsum(rng.normal(size=(1, steps + 1, 3, 3)), axis=1)
    result = SimpleNamespace(states=states, flying=np.ones((1, steps + 1, 3), dtype=bool),
                             steps=np.array([steps]))
    goals = rng.uniform(-10, 10, size=(3, 2))
    path = tmp_path / "snapshots.png"
    figures.snapshots([("learned choice", result), ("random choice", result)], goals,
                      SimulationParams(speed=6.0, danger_radius=4.0), path, "a title",
                      n_times=3, convoy=("run 0", result, goals))
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
