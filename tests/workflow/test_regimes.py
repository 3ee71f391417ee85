"""config/safe3.yaml and config/large_n.yaml at tiny size, with the three-vehicle check and the
L sweep: everything they add is reachable from `snakemake --configfile <variant>`.

Each test runs Snakemake on ``config/ci.yaml`` with the variant's own keys merged in (the keys
that define the variant, read from the variant file itself) and tiny check sizes.
"""

import copy

import pandas as pd
import pytest
import yaml

from safeinit.pipeline.config import read_config_file, validate_config
from test_workflow import REPO, snakemake, tiny_config, write_config

pytestmark = pytest.mark.slow

TINY_CHECK = {"runs": 120, "start_value_above": 1.5, "confidence": 0.95, "variants": {
    "default": {}, "goal_only": {"description": "no safety", "safety": {"controller": "goal_only"}}}}
TINY_SWEEP = {"sizes": [1, 2, 4], "n_runs": 12}


def merged(base, override):
    """``base`` with ``override`` merged in, mapping by mapping (as ``base:`` files merge)."""
    out = copy.deepcopy(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merged(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def variant_keys(name):
    """The keys the variant file sets itself (not those it inherits from its base)."""
    raw = yaml.safe_load((REPO / "config" / f"{name}.yaml").read_text())
    return {k: v for k, v in raw.items() if k not in ("base", "output_dir", "mlflow")}


def test_variant_files_are_valid_and_write_apart():
    outputs, stores = set(), set()
    for name in ("safe3", "large_n", "robust", "scaled"):
        config = validate_config(read_config_file(REPO / "config" / f"{name}.yaml"))
        outputs.add(config["output_dir"])
        stores.add(config["mlflow"]["tracking_uri"])
        assert config["output_dir"].startswith("results/") and config["output_dir"] != "results"
        assert config["mlflow"]["tracking_uri"].startswith(f"sqlite:///{config['output_dir']}/")
    assert len(outputs) == len(stores) == 4
    large = validate_config(read_config_file(REPO / "config" / "large_n.yaml"))
    assert large["n_vehicles"] == list(range(4, 11))
    assert [large["training"]["mlp"]["hidden_units"][str(n)] for n in range(4, 11)] == \
        [10, 15, 20, 25, 30, 35, 40]


def test_tiny_safe3_runs_the_check_and_the_l_sweep(tmp_path):
    config = merged(tiny_config(), variant_keys("safe3"))
    # N = 4 only: under the safe3 controller all 40 validation runs of the tiny N = 3 data set
    # succeed, and training refuses a split without both classes (config.py's split check)
    config["n_vehicles"] = [4]
    config["three_vehicle_check"] = TINY_CHECK
    config["l_sweep"] = TINY_SWEEP
    write_config(tmp_path, config)
    # only what the assertions read: the selectors, the protocol study and MLflow are not built
    snakemake(tmp_path, "results/tables/three_vehicle_check.csv", "results/tables/v6_r4_l_sweep.csv",
              "results/figures/v6_r4/l_sweep.png", "results/tables/v6_r4_paper_layout.csv")
    tables = tmp_path / "results" / "tables"
    check = pd.read_csv(tables / "three_vehicle_check.csv")
    assert list(check["variant"]) == ["default", "goal_only"]
    assert check["thresholds"].iloc[0] == "1.5 3"  # the safe3 controller is the checked default
    assert bool(check["prefer_positive_avoider"].iloc[0])
    assert check["violating_runs"].iloc[1] > check["violating_runs"].iloc[0]
    sweep = pd.read_csv(tables / "v6_r4_l_sweep.csv")
    assert list(sweep.columns)[:5] == ["setting", "n_vehicles", "n_fixed", "L", "strategy"]
    cells = {(n, f) for n in config["n_vehicles"] for f in range(n)}
    assert set(zip(sweep["n_vehicles"], sweep["n_fixed"])) == cells
    assert set(sweep["L"]) == {1, 2, 4}
    assert len(sweep) == len(cells) * 3 * 4
    assert (tmp_path / "results" / "figures" / "v6_r4" / "l_sweep.png").stat().st_size > 0
    layout = pd.read_csv(tables / "v6_r4_paper_layout.csv", dtype=str)
    assert list(layout["N"]) == ["4", "4"]


def test_tiny_large_n_reaches_ten_vehicles(tmp_path):
    keys = variant_keys("large_n")
    ns = [min(keys["n_vehicles"]), max(keys["n_vehicles"])]  # 4 and 10: the ends of the range
    config = tiny_config()
    config["n_vehicles"] = ns
    config["data"]["runs"] = {str(n): 200 for n in ns}
    config["training"]["mlp"]["hidden_units"] = {
        str(n): keys["training"]["mlp"]["hidden_units"][str(n)] for n in ns}
    config["evaluation"]["n_runs"] = 8
    config["selectors"] = keys["selectors"]  # off, as in the variant (no scene data for N = 10)
    config["any_n"] = None  # set_net_any at tiny size: test_workflow.py's test of it
    write_config(tmp_path, config)
    snakemake(tmp_path, "results/tables/v6_r4_cells.csv")  # the studies of the base: not needed
    cells = pd.read_csv(tmp_path / "results" / "tables" / "v6_r4_cells.csv")
    assert set(zip(cells["n_vehicles"], cells["n_fixed"])) == \
        {(n, f) for n in ns for f in range(n)}
    assert cells["oracle_p_s"].ge(cells["learned_p_s"]).all()
