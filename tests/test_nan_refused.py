"""NaN never means "safe" in the API (issue 14.6): lookup, controls and metric inputs refuse it."""

import subprocess
from pathlib import Path

import numpy as np
import pytest

from safeinit.evaluation import statistics as evaluation
from safeinit.sim.controller import team_controls
from safeinit.sim.simulator import SimulationParams

REPO = Path(__file__).resolve().parents[1]


def test_lookup_refuses_nan_instead_of_returning_no_conflict(small_value_grid):
    inside = np.array([[2.0, 0.0, np.pi]])
    assert small_value_grid.lookup(inside)[0][0] < 0  # head-on, 2 m apart: unsafe
    for position in ([np.nan, 0.0, np.pi], [2.0, np.nan, np.pi], [2.0, 0.0, np.nan]):
        with pytest.raises(ValueError, match="NaN"):
            small_value_grid.lookup(np.array([position]))
    with pytest.raises(ValueError, match="NaN"):
        small_value_grid.avoidance_turn(np.array([[np.nan, 0.0, 0.0]]))


def test_team_controls_refuses_a_nan_heading_in_a_real_conflict(small_value_grid):
    params = SimulationParams(6.0, 4.0)
    states = np.array([[-3.0, 0.0, 0.0], [3.0, 0.0, np.pi]])  # head-on, 6 m apart
    goals = np.array([[20.0, 0.0], [-20.0, 0.0]])
    _, partners, _ = team_controls(states, goals, small_value_grid, params)
    assert (partners >= 0).any()  # the real conflict gets an avoider
    states[1, 2] = np.nan
    with pytest.raises(ValueError, match="finite"):
        team_controls(states, goals, small_value_grid, params)


def test_metric_inputs_refuse_a_success_with_violations_and_negative_counts():
    success = np.array([[True, False], [False, True]])
    learned, random = np.array([0, 1]), np.array([1, 0])
    for violations, message in (([[1, 0], [0, 0]], "success"), ([[0, -1], [0, 0]], ">= 0")):
        with pytest.raises(ValueError, match=message):
            evaluation.cell_metrics(success, np.array(violations), learned, random, 2,
                                    evaluation.Intervals(0.95, 50, np.random.default_rng(0)))


@pytest.mark.parametrize("folder", ["results/tables", "results/prefer_positive/tables",
                                    "tests/expected/ci_tables"])
def test_gitignore_covers_the_temp_files_of_atomic_writes(folder, tmp_path):
    from safeinit.core.io import atomic_path

    with atomic_path(tmp_path / "v6_r4_cells.csv") as tmp:
        name = tmp.name  # the pattern atomic_path really uses, e.g. .v6_r4_cells.csv.ab12.tmp.csv
    candidate = f"{folder}/{name}"
    ignored = subprocess.run(["git", "check-ignore", "-q", "--no-index", candidate], cwd=REPO)
    assert ignored.returncode == 0, f"{candidate} is not ignored by .gitignore"
