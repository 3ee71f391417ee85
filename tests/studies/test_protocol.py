"""The protocol study: expected-random p_s per reading, keyed like the evaluation; its tables."""

import math

import numpy as np
import pandas as pd
import pytest

from safeinit.studies import protocol as ps
from safeinit.evaluation.paper_tables import load_paper_tables
from safeinit.models import make_model
from safeinit.evaluation.cells import Cell, evaluate_cell
from safeinit.sim.scenarios import PROTOCOLS, ScenarioParams
from safeinit.sim.simulator import SimulationParams

SIM = SimulationParams(speed=6.0, danger_radius=4.0)


@pytest.fixture(scope="module")
def tiny_cells(small_value_grid):
    return [ps.study_cell(Cell("v6_r4", 4, f, 5, ScenarioParams(), small_value_grid, SIM), p,
                          n_runs=6, n_candidates=4)
            for p in PROTOCOLS for f in (0, 3)]


def test_study_cell_is_the_evaluations_expected_random(small_value_grid, tiny_cells):
    """Same generators as the evaluation: region, 6 runs, L = 4 -> evaluate_cell's number."""
    rng = np.random.default_rng(0)
    model = make_model("logistic", 4, {"logistic": {"C": 1.0}}, random_state=0)
    X = rng.normal(size=(40, 24))
    model.fit(X, (X[:, 0] > 0).astype(int))
    ev = {"n_runs": 6, "n_candidates": 4, "n_bootstrap": 20, "confidence": 0.95}
    cell = Cell("v6_r4", 4, 3, 5, ScenarioParams(protocol="region"), small_value_grid, SIM)
    metrics, _, runs = evaluate_cell(cell, model, ev, "cos_sin")
    cell = next(c for c in tiny_cells if c["protocol"] == "region" and c["n_fixed"] == 3)
    assert cell["expected_random_p_s"] == pytest.approx(metrics["expected_random_p_s"])
    assert cell["oracle_p_s"] == pytest.approx(metrics["oracle_p_s"])
    assert cell["expected_random_timeout_runs"] == pytest.approx(
        metrics["expected_random_timeout_runs"])
    assert set(cell) >= {"protocol", "setting", "n_vehicles", "n_fixed", "n_runs", "n_candidates"}
    for c in tiny_cells:
        assert 0.0 <= c["expected_random_p_s"] <= c["oracle_p_s"] <= 100.0


def test_study_table_and_summary(tiny_cells):
    paper = load_paper_tables()
    table = ps.study_table(tiny_cells, paper)
    assert list(table.columns) == list(ps.STUDY_COLUMNS)
    assert table["protocol"].tolist() == [p for p in PROTOCOLS for _ in (0, 3)]
    row = table[(table["protocol"] == "jittered") & (table["n_fixed"] == 3)].iloc[0]
    assert row["paper_random_p_s"] == 76.0  # v6_r4, N = 4, N_fixed = 3 (Table I)
    assert row["diff_p_s"] == pytest.approx(row["expected_random_p_s"] - 76.0)
    summary = ps.study_summary(table)
    assert list(summary.columns) == list(ps.SUMMARY_COLUMNS)
    region = summary[(summary["protocol"] == "region") & (summary["setting"] == "all")].iloc[0]
    d = table[table["protocol"] == "region"]["diff_p_s"].to_numpy()
    assert region["n_cells"] == 2
    assert region["rms_diff_p_s"] == pytest.approx(math.sqrt(np.mean(d ** 2)))
    assert region["mean_diff_p_s"] == pytest.approx(d.mean())
    with pytest.raises(ValueError, match="duplicate"):
        ps.study_table(tiny_cells + tiny_cells[:1], paper)


def test_summary_skips_cells_the_paper_lacks():
    cells = [{"protocol": "region", "setting": "v6_r4", "n_vehicles": n, "n_fixed": 0,
              "n_runs": 1, "n_candidates": 1, "expected_random_p_s": 70.0,
              "expected_random_p_s_se": 1.0, "oracle_p_s": 90.0,
              "expected_random_violations_per_run": 0.0, "expected_random_timeout_runs": 0.0}
             for n in (3, 4)]
    table = ps.study_table(cells, load_paper_tables())
    assert math.isnan(table.loc[0, "paper_random_p_s"])  # the paper has no N = 3
    summary = ps.study_summary(table)
    assert summary["n_cells"].tolist() == [1, 1]
    assert summary.loc[0, "rms_diff_p_s"] == pytest.approx(abs(70.0 - 75.5))


def test_plot_study_writes_a_png(tmp_path, tiny_cells, saved_figures):
    from _figures import is_png, legend_labels, only

    path = tmp_path / "study.png"
    ps.plot_study(ps.study_table(tiny_cells, load_paper_tables()), path, "region")
    assert is_png(path)
    assert not list(tmp_path.glob(".*.tmp*"))
    fig = only(saved_figures)
    ax, = [a for a in fig.axes]  # v6_r4, N = 4 only
    assert ax.get_title() == "v6_r4, N = 4"
    assert len(ax.containers) == len(PROTOCOLS)
    assert legend_labels(fig.legends[0]) == ["paper"] + [
        p + (" (default)" if p == "region" else "") for p in PROTOCOLS]


def _study_table():
    """Two settings, N = 3 (not in the paper) and N = 4, two readings, rows shuffled; the value
    encodes its key, the paper's random row ``70 + N_fixed`` where it has one."""
    rows = []
    for s, setting in enumerate(("v6_r4", "v5_r5")):
        for n in (3, 4):
            for f in range(n):
                for k, protocol in enumerate(("region", "jittered")):
                    rows.append({"protocol": protocol, "setting": setting, "n_vehicles": n,
                                 "n_fixed": f,
                                 "expected_random_p_s": 50.0 + 10 * k + 5 * s + n + f / 10,
                                 "expected_random_p_s_se": 1.0 + k,
                                 "paper_random_p_s": 70.0 + f if n == 4 else np.nan})
    table = pd.DataFrame(rows)
    return pd.concat([table.iloc[:2], table.iloc[2:].sample(frac=1.0, random_state=1)])


def test_plot_study_panels_lines_and_paper_points(tmp_path, saved_figures):
    from _figures import is_png, legend_labels, lines_with_marker, only, points

    path = tmp_path / "study.png"
    ps.plot_study(_study_table(), path, default_protocol="jittered", n_vehicles=[4, 3])
    fig = only(saved_figures)
    assert is_png(path)
    assert fig.get_suptitle() == ("Expected-random success per protocol reading vs the paper's "
                                  "random rows")
    assert len(fig.axes) == 2 * 2  # settings (sorted) x N (as given)
    assert [ax.get_title() for ax in fig.axes] == ["v5_r5, N = 4", "v5_r5, N = 3",
                                                   "v6_r4, N = 4", "v6_r4, N = 3"]
    assert [ax.get_ylabel() for ax in fig.axes] == ["random p_s (%)", "", "random p_s (%)", ""]
    for ax, (s, n) in zip(fig.axes, [(1, 4), (1, 3), (0, 4), (0, 3)]):
        assert ax.get_xlabel() == "N_fixed"
        assert list(ax.get_xticks()) == list(range(n))
        # one line with 95 % error bars per reading, in the table's order, sorted by N_fixed
        region, jittered = ax.containers
        assert (region.get_label(), jittered.get_label()) == ("region", "jittered (default)")
        for k, container in enumerate((region, jittered)):
            line = container.lines[0]
            x, y = line.get_xydata().T
            np.testing.assert_array_equal(x, range(n))
            np.testing.assert_allclose(y, 50.0 + 10 * k + 5 * s + n + np.arange(n) / 10)
            assert line.get_linewidth() == (2.5 if k == 1 else 1.2)
            bars = container.lines[2][0].get_segments()
            np.testing.assert_allclose([b[1, 1] - b[0, 1] for b in bars], [2 * 1.96 * (1 + k)] * n)
        # the paper's random row as black squares, where the paper has the cell (N = 4 only)
        paper = lines_with_marker(ax, "s")
        if n == 4:
            assert len(paper) == 1 and paper[0].get_color() == "k"
            assert paper[0].get_linestyle() == "None"  # points: their order does not show
            np.testing.assert_allclose(points(paper), [[f, 70.0 + f] for f in range(4)])
        else:
            assert paper == []
    legend, = fig.legends
    assert legend_labels(legend) == ["paper", "region", "jittered (default)"]  # lines first


def test_plot_study_legend_names_the_paper_points_of_any_panel(tmp_path, saved_figures):
    from _figures import legend_labels, only

    table = _study_table()
    ps.plot_study(table[table["setting"] == "v6_r4"], tmp_path / "study.png", "region")
    fig = only(saved_figures)
    assert [ax.get_title() for ax in fig.axes] == ["v6_r4, N = 3", "v6_r4, N = 4"]
    assert "paper" in legend_labels(fig.legends[0])
