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


def test_plot_study_writes_a_png(tmp_path, tiny_cells):
    path = tmp_path / "study.png"
    ps.plot_study(ps.study_table(tiny_cells, load_paper_tables()), path, "region")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*.tmp*"))
