"""The robust experiment's rules (workflow/rules/robust.smk) end to end on the tiny run: added to
a finished tiny run, the `robust` section plans only its own jobs, and its tables agree with the
nominal experiment's where the world is nominal."""

import shutil

import pandas as pd
import pytest

from test_workflow import planned, snakemake, tiny_config, write_config  # noqa: F401
from test_workflow import tiny_run  # noqa: F401  (the session's finished tiny run)

pytestmark = pytest.mark.slow

ROBUST = {"levels": ["none", "high"], "mc_draws": 2, "three_vehicle_runs": 150}


def test_the_robust_section_adds_its_jobs_and_agrees_with_the_nominal_experiment(tiny_run,
                                                                                 tmp_path):
    shutil.copytree(tiny_run, tmp_path, symlinks=True, dirs_exist_ok=True,
                    ignore=shutil.ignore_patterns("locks", "incomplete", "shadow"))
    config = tiny_config()
    config["robust"] = ROBUST
    write_config(tmp_path, config)
    rules = {rule for rule, _ in planned(tmp_path)}
    assert rules and all(r.startswith("robust_") or r == "all" for r in rules), rules
    snakemake(tmp_path)
    assert planned(tmp_path) == set()  # a finished run plans nothing
    tables = tmp_path / "results" / "tables"
    df = pd.read_csv(tables / "robust_selectors.csv", dtype={"n_vehicles": str, "n_fixed": str})
    cells = df[df["n_vehicles"] != "all"]
    names = ["paper_mlp", "paper_mlp_nominal", "interaction_gbm", "interaction_gbm_nominal",
             "set_net", "set_net_nominal", "random", "nominal_rollout", "mc_rollout_2",
             "hybrid_2", "hybrid_3"]
    assert list(dict.fromkeys(df["selector"])) == names
    assert list(dict.fromkeys(df["level"])) == ["none", "high"]
    assert len(cells) == 2 * (3 + 4) * len(names)  # levels x cells (N = 3, 4) x selectors
    # the nominal world: the nominal experiment's outcomes, rollout and selectors
    nominal = pd.read_csv(tables / "v6_r4_selectors.csv", dtype={"n_vehicles": str,
                                                                 "n_fixed": str})
    nominal = nominal[nominal["n_vehicles"] != "all"].set_index(["selector", "n_vehicles",
                                                                 "n_fixed"]).sort_index()
    key = ["selector", "n_vehicles", "n_fixed"]
    none = cells[cells["level"] == "none"].set_index(key).sort_index()
    for mine, theirs in (("nominal_rollout", "rollout"), ("mc_rollout_2", "rollout"),
                         ("set_net", "set_net"), ("set_net_nominal", "set_net"),
                         ("random", "random"), ("hybrid_2", "hybrid_2")):
        left = none.loc[mine, ["p_s", "violations_per_run", "expected_random_p_s"]]
        right = nominal.loc[theirs, ["p_s", "violations_per_run", "expected_random_p_s"]]
        pd.testing.assert_frame_equal(left, right, check_names=False)
    # the high world: its own outcomes and its own selectors
    high = cells[cells["level"] == "high"].set_index(key).sort_index()
    assert (high.loc["random", "expected_random_p_s"]
            != none.loc["random", "expected_random_p_s"]).any()
    trained_there = tmp_path / "results" / "robust" / "high" / "selectors" / "v6_r4" / "N4"
    assert (trained_there / "set_net.json").exists()
    assert (trained_there / "paper_mlp.json").exists()
    timing = pd.read_csv(tables / "robust_online_timing.csv")
    mean = timing.groupby(["level", "selector"])["online_time_s"].mean()
    assert mean[("high", "mc_rollout_2")] > mean[("high", "nominal_rollout")] > 0
    grid = pd.read_csv(tables / "robust_grid.csv", dtype={"n_vehicles": str})
    assert set(grid["grid"]) == {"nominal", "robust"}
    pooled = grid[grid["n_vehicles"] == "all"]
    assert len(pooled) == 2 * 2
    assert (pooled[pooled["grid"] == "nominal"]["violations_ratio"] == 1).all()
    check = pd.read_csv(tables / "robust_three_vehicle_check.csv")
    assert sorted(zip(check["level"], check["grid"])) == sorted(
        (lv, g) for lv in ("none", "high") for g in ("nominal", "robust"))
    assert (tmp_path / "results" / "figures" / "robust_levels.png").stat().st_size > 10_000
