"""Learning curves (safeinit.studies.learning_curve): sizes, nested shards, cell metrics, the table."""

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from safeinit.pipeline.config import run_config, validate_config
from safeinit.studies.learning_curve import (cell_metrics, curve_point, curve_runs, curve_settings,
                                     curve_table,
                                     make_curve_selector, plot_curves, prefix_rows, shard_ranges,
                                     shards_for)
from safeinit.sim.scenarios import ScenarioParams, training_runs
from safeinit.selection.selectors import ConstantSelector, OutcomeSelector

ROOT = Path(__file__).resolve().parents[2]


def test_sizes_and_nested_shard_ranges():
    assert curve_runs(5000, [1, 3, 10, 30]) == [5000, 15000, 50000, 150000]
    with pytest.raises(ValueError, match="multiples"):
        curve_runs(5000, [0])
    small, large = shard_ranges(10000, 2500), shard_ranges(300000, 2500)
    assert small == large[:len(small)]  # the smaller set's shards are the larger set's first ones
    assert shard_ranges(6000, 2500) == [(0, 2500), (2500, 5000), (5000, 6000)]
    assert shards_for(15000, 2500) == 6 and shards_for(5000, 2500) == 2


def test_prefix_rows_takes_the_first_runs_and_refuses_gaps():
    df = pd.DataFrame({"run_index": [3, 0, 2, 1, 4], "label": [1, 0, 1, 0, 1]})
    out = prefix_rows(df, 3)
    assert out["run_index"].tolist() == [0, 1, 2] and out["label"].tolist() == [0, 0, 1]
    with pytest.raises(ValueError, match="runs 0..5"):
        prefix_rows(df.iloc[1:], 6)


def _cell(rng, runs=30, n_cand=5, n=4):
    success = rng.random((runs, n_cand)) < 0.4
    return {"candidates": rng.uniform(-10, 10, size=(runs, n_cand, n, 3)),
            "goals": rng.uniform(-10, 10, size=(runs, n, 2)),
            "fixed_mask": np.zeros((runs, n), dtype=bool), "success": success,
            "violations": np.where(success, 0, 1)}


def test_cell_metrics_of_the_oracle_and_of_a_fixed_index():
    rng = np.random.default_rng(0)
    cells = {0: _cell(rng), 1: _cell(rng)}
    for f, cell in cells.items():
        oracle = cell_metrics(OutcomeSelector(cell["success"], cell["violations"]), {f: cell})[0]
        assert oracle["chosen_p_s"] == oracle["oracle_p_s"] and oracle["gap_closed"] == 1.0
        assert oracle["random_p_s"] == pytest.approx(100 * cell["success"].mean())
    first = cell_metrics(ConstantSelector([1.0, 0, 0, 0, 0]), cells)
    assert [r["n_fixed"] for r in first] == [0, 1]
    for r, cell in zip(first, cells.values()):
        assert r["chosen_p_s"] == pytest.approx(100 * cell["success"][:, 0].mean())


@pytest.mark.slow  # a fit, a plot and matplotlib's import: about 10 s
def test_a_curve_point_and_its_table_row(tmp_path, saved_figures):
    config = validate_config(run_config({}))
    selector = make_curve_selector("logistic", 4, config, random_state=1)
    states, goals = training_runs(np.random.default_rng(2), 4, 300, ScenarioParams())
    # learnable from the plain map (linear in its cos th columns, whatever the vehicle order)
    score = np.cos(states[..., 2]).sum(axis=1)
    labels = (score > np.median(score)).astype(int)
    cells = {0: _cell(np.random.default_rng(3), n=4)}
    point = curve_point(selector, (states, goals, labels), cells, 0.2, 1)
    assert point["dataset"]["size"] == 300 and point["validation"]["auc"] > 0.6
    assert len(point["cells"]) == 1 and point["mean_gap_closed"] == point["cells"][0]["gap_closed"]
    point.update(setting="s", n_vehicles=4, multiple=1, runs=300)
    table = curve_table([{**point, "multiple": 3, "runs": 900}, point])
    assert table["runs"].tolist() == [300, 900]
    plot_curves(table, tmp_path / "curve.png")
    assert (tmp_path / "curve.png").stat().st_size > 1000
    fig, = saved_figures
    assert [len(ax.get_lines()) for ax in fig.axes] == [1, 1, 1]  # one (selector, N) per panel
    with pytest.raises(ValueError, match="learning_curve.selectors"):
        make_curve_selector("nope", 4, config, 1)


def test_plot_curves_draws_one_line_per_selector_and_n_in_each_panel(tmp_path, saved_figures):
    from _figures import is_png, legend_labels, only

    rows = [{"selector": name, "n_vehicles": n, "simulations": sims,
             "validation_auc": 0.5 + k / 10 + n / 100 + sims / 1e6,
             "held_out_top1_success": 0.4 + k / 10 + n / 100 + sims / 1e6,
             "mean_gap_closed": k / 10 + n / 100 + sims / 1e6}
            for k, (name, n) in enumerate([("logistic", 3), ("logistic", 4), ("mlp", 4)])
            for sims in (1000, 3000, 10000)]
    table = pd.DataFrame(rows[::-1])  # the lines follow the sorted (selector, N), not the rows
    path = tmp_path / "curve.png"
    plot_curves(table, path, title="v6_r4")
    fig = only(saved_figures)
    assert is_png(path)
    assert fig.get_suptitle() == "v6_r4"
    assert len(fig.axes) == 3
    assert [ax.get_ylabel() for ax in fig.axes] == [
        "validation AUC", "held-out scenes: top-1 success",
        "mean share of the random -> oracle gap closed"]
    for ax, base in zip(fig.axes, (0.5, 0.4, 0.0)):
        assert ax.get_xscale() == "log"
        assert ax.get_xlabel() == "simulations in the training data"
        lines = ax.get_lines()
        assert len(lines) == 3  # (logistic, 3), (logistic, 4), (mlp, 4)
        for k, (line, n) in enumerate(zip(lines, (3, 4, 4))):
            sims = np.sort(line.get_xdata())
            np.testing.assert_array_equal(sims, [1000, 3000, 10000])
            np.testing.assert_allclose(line.get_ydata(),
                                       base + k / 10 + n / 100 + np.asarray(line.get_xdata()) / 1e6)
    assert fig.axes[0].get_legend() is None and fig.axes[2].get_legend() is None
    assert legend_labels(fig.axes[1].get_legend()) == ["logistic (N=3)", "logistic (N=4)",
                                                       "mlp (N=4)"]


def test_augmented_fit_adds_the_images_of_the_training_split_only():
    config = validate_config(run_config({}))
    selector = make_curve_selector("logistic", 4, config, random_state=1)
    states, goals = training_runs(np.random.default_rng(5), 4, 200, ScenarioParams())
    labels = np.arange(200) % 2
    from safeinit.selection.selectors import fit_selector

    report = fit_selector(selector, states, goals, labels, 0.2, 1, augment=["mirror"])
    assert report["augment"] == ["mirror"]
    assert report["augmented_train_size"] == 2 * report["dataset"]["train_size"]
    assert report["dataset"]["validation_size"] == 40


def test_curve_settings_fill_defaults_and_name_bad_keys():
    config = {"n_vehicles": [4, 5, 6], "learning_curve": None}
    assert curve_settings(config) is None
    config["learning_curve"] = {"n_vehicles": [4]}
    out = curve_settings(config)
    assert out["multiples"] == [1, 3, 10, 30] and out["n_vehicles"] == [4] and out["cells"] is None
    for bad, key in (({"n_vehicles": [7]}, "n_vehicles"), ({"multiples": [0]}, "multiples"),
                     ({"bogus": 1}, "unknown"), ({"max_multiple": {"mlp": 0}}, "max_multiple")):
        config["learning_curve"] = bad
        with pytest.raises(ValueError, match=key):
            curve_settings(config)


@pytest.mark.slow  # one snakemake dry run, about 10 s
def test_the_learning_curve_rules_plan_nested_shards_and_capped_points(tmp_path):
    """Rules of workflow/rules/learning_curve.smk on the tiny configuration: 3x of 300 runs in
    shards of 150 is 6 shards; the 1x point reads the first 2 of them; max_multiple drops the
    capped selector's 3x point; without the section no learning-curve rule exists."""
    import re
    import subprocess

    import yaml

    from safeinit.pipeline.config import read_config_file

    config = read_config_file(ROOT / "config" / "ci.yaml")
    config.pop("base", None)
    config["learning_curve"] = {"selectors": ["paper_mlp", "logistic", "set_net"],
                                "multiples": [1, 3], "n_vehicles": [4],
                                "max_multiple": {"logistic": 1}}
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(config))
    snakemake = Path(sys.executable).parent / "snakemake"
    proc = subprocess.run([str(snakemake), "-s", str(ROOT / "Snakefile"), "-d", str(tmp_path),
                           "--configfile", str(tmp_path / "c.yaml"), "-n", "learning_curve",
                           "--cores", "1"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    counts = dict(re.findall(r"^(learning_curve\w*)\s+(\d+)$", proc.stdout, re.M))
    # set_net's 3x point needs 3 x 50 scenes in shards of 50; every point the first (held out)
    assert counts == {"learning_curve_shard": "6", "learning_curve_scene_shard": "3",
                      "learning_curve_point": "5", "learning_curve_table": "1",
                      "learning_curve": "1"}, proc.stdout[-2000:]
    point_1x = proc.stdout.split("output: results/ci/learning_curve/v6_r4/N4/paper_mlp_x1.json")[0]
    point_1x = point_1x.rsplit("rule learning_curve_point", 1)[-1]
    assert "shard001.parquet" in point_1x and "scenes000.npz" in point_1x
    assert "scenes001.npz" not in point_1x
    set_3x = proc.stdout.split("output: results/ci/learning_curve/v6_r4/N4/set_net_x3.json")[0]
    set_3x = set_3x.rsplit("rule learning_curve_point", 1)[-1]
    assert "scenes002.npz" in set_3x and ".parquet" not in set_3x
    config["learning_curve"] = None
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(config))
    proc = subprocess.run([str(snakemake), "-s", str(ROOT / "Snakefile"), "-d", str(tmp_path),
                           "--configfile", str(tmp_path / "c.yaml"), "-n", "learning_curve",
                           "--cores", "1"], capture_output=True, text=True, timeout=300)
    assert proc.returncode != 0 and "learning_curve" in proc.stdout + proc.stderr


def test_readme_table_has_a_column_per_size_and_dashes_for_capped_points():
    from safeinit.studies.learning_curve import readme_table

    table = pd.DataFrame({"setting": ["s"] * 3, "n_vehicles": [4] * 3,
                          "selector": ["a", "a", "b"], "multiple": [1, 3, 1],
                          "validation_auc": [0.7, 0.75, 0.8], "mean_gap_closed": [0.3, 0.4, 0.5]})
    text = readme_table(table)
    assert "| s | 4 | a | 0.700 / - / 0.30 | 0.750 / - / 0.40 |" in text
    assert "| s | 4 | b | 0.800 / - / 0.50 | - |" in text
    table["held_out_top1_success"] = [0.9, 0.91, 0.95]
    assert "| s | 4 | a | 0.700 / 0.900 / 0.30 | 0.750 / 0.910 / 0.40 |" in readme_table(table)


def _fake_scenes(count, n=3, candidates=4, seed=0):
    """Scenes with the arrays of safeinit.datasets.scene_shards (drawn, not simulated), in scene order."""
    from safeinit.sim.scenarios import ScenarioParams, training_runs

    rng = np.random.default_rng(seed)
    states, goals = training_runs(rng, n, count * candidates, ScenarioParams())
    return {"scene_index": np.arange(count), "n_fixed": np.zeros(count, dtype=int),
            "goals": goals.reshape(count, candidates, n, 2)[:, 0],
            "fixed_mask": np.zeros((count, n), dtype=bool),
            "candidates": states.reshape(count, candidates, n, 3),
            "success": rng.random((count, candidates)) < 0.5,
            "violations": rng.integers(0, 3, (count, candidates)).astype(float)}


def test_scene_points_hold_out_the_default_scenes_and_nest():
    from safeinit.studies.learning_curve import curve_scene_split
    from safeinit.selection.scene_training import split_scenes

    scenes = _fake_scenes(150)
    default_train, default_val = split_scenes(50, 0.2, 7, "v6_r4", 3)
    train, held = curve_scene_split(scenes, 50, 1, 0.2, 7, "v6_r4", 3)
    assert np.array_equal(train["scene_index"], default_train)     # 1x: the default's training
    assert np.array_equal(held["scene_index"], default_val)
    train3, held3 = curve_scene_split(scenes, 50, 3, 0.2, 7, "v6_r4", 3)
    assert np.array_equal(held3["scene_index"], default_val)       # the same scenes held out
    assert set(train3["scene_index"]) == set(range(150)) - set(default_val)
    assert np.array_equal(train3["candidates"][:len(default_train)], train["candidates"])
    with pytest.raises(ValueError, match="scenes 0..199"):
        curve_scene_split(scenes, 50, 4, 0.2, 7, "v6_r4", 3)


@pytest.mark.slow  # a small set-network fit: about 10 s
def test_a_scene_curve_point_reports_held_out_top1_and_cells(small_value_grid):
    from safeinit.studies.learning_curve import curve_scene_split, curve_table, scene_curve_point

    config = validate_config(run_config({}))
    config["selectors"] = {**config.get("selectors", {}),
                           "set_net": {**config["selectors"]["set_net"], "epochs": 2,
                                       "hidden_units": 8, "edge_units": 4}}
    selector = make_curve_selector("set_net", 3, config, random_state=1, grid=small_value_grid,
                                   setting={"speed": 6.0, "danger_radius": 4.0})
    train, held = curve_scene_split(_fake_scenes(60), 30, 2, 0.2, 7, "v6_r4", 3)
    cells = {0: _cell(np.random.default_rng(3), n=3)}
    point = scene_curve_point(selector, train, held, cells)
    assert point["simulations"] == point["dataset"]["train_size"] == 54 * 4
    assert point["within_scene"]["scenes"] == 6 and 0 <= point["within_scene"]["top1_success"] <= 1
    assert len(point["cells"]) == 1
    point.update(setting="s", n_vehicles=3, multiple=2, runs=60)
    row = curve_table([point]).iloc[0]
    assert row["simulations"] == 216 and row["held_out_top1_success"] == pytest.approx(
        point["within_scene"]["top1_success"])
    with pytest.raises(ValueError, match="value grid"):
        make_curve_selector("set_net", 3, config, 1)
