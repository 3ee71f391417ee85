"""Config validation: every kind of bad input is rejected with a message naming the key."""

import copy
from pathlib import Path

import pytest
import yaml

from safeinit.config import ConfigError, canonical, load_config, validate_config

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def good():
    return yaml.safe_load((REPO / "config.yaml").read_text())


def test_shipped_configs_are_valid():
    full = load_config(REPO / "config.yaml")
    assert sorted(full["settings"]) == ["v5_r5", "v6_r4"]
    assert full["n_vehicles"] == [4, 5, 6]
    assert full["data"]["runs"] == {"4": 5000, "5": 10000, "6": 10000}
    assert load_config(REPO / "config" / "ci.yaml")["value_grid"]["n_points"] == [31, 31, 31]


def _set(path, value):
    def mutate(config):
        node = config
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value
    return mutate


def _drop(path):
    def mutate(config):
        node = config
        for key in path[:-1]:
            node = node[key]
        del node[path[-1]]
    return mutate


BAD = [
    ("negative speed", _set(["settings", "v6_r4", "speed"], -6.0), "settings.v6_r4.speed"),
    ("grid with 2 points", _set(["value_grid", "n_points"], [101, 2, 101]), "value_grid.n_points[1]"),
    ("threshold <= 0", _set(["safety", "threshold"], 0.0), "safety.threshold[0]"),
    ("threshold list with 0", _set(["safety", "threshold"], [1.5, 0.0]), "safety.threshold[1]"),
    ("unknown key", _set(["training", "mlp", "hiden_units"], 3), "training.mlp"),
    ("unknown top-level key", _set(["sed"], 3), "<top level>"),
    ("string tolerance (YAML 1e-3)", _set(["value_grid", "tolerance"], "1e-3"), "value_grid.tolerance"),
    ("wrong type", _set(["evaluation", "n_runs"], "200"), "evaluation.n_runs"),
    ("bad enum", _set(["value_grid", "spatial_scheme"], "weno3"), "value_grid.spatial_scheme"),
    ("missing key", _drop(["vehicle", "goal_radius"]), "vehicle"),
    ("reversed range", _set(["value_grid", "x_range"], [25.0, -25.0]), "value_grid.x_range"),
    ("domain misses the danger disk", _set(["value_grid", "y_range"], [-3.0, 3.0]), "value_grid.y_range"),
    ("no runs for an N", _set(["n_vehicles"], [4, 5, 6, 7]), "data.runs"),
    ("evaluation model not trained", _set(["training", "models"], ["logistic"]), "evaluation.model"),
    ("dt above t_max", _set(["simulation", "dt"], 50.0), "simulation.dt"),
    ("confidence of 1", _set(["evaluation", "confidence"], 1.0), "evaluation.confidence"),
    ("zero threads", _set(["simulation", "threads"], 0), "simulation.threads"),
]


@pytest.mark.parametrize("label, mutate, key", BAD, ids=[b[0] for b in BAD])
def test_bad_config_names_the_key(good, label, mutate, key):
    config = copy.deepcopy(good)
    mutate(config)
    with pytest.raises(ConfigError) as info:
        validate_config(config)
    assert f"config key '{key}'" in str(info.value), str(info.value)


def test_yaml_integer_keys_and_scalar_threshold_are_normalised(good):
    config = copy.deepcopy(good)
    config["data"]["runs"] = {4: 10, 5: 10, 6: 10}
    config["safety"]["threshold"] = 1.5
    checked = validate_config(config)
    assert checked["data"]["runs"] == {"4": 10, "5": 10, "6": 10}
    assert checked["safety"]["threshold"] == [1.5]


def test_bad_file_names_the_file(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("seed: [unclosed\n")
    with pytest.raises(ConfigError, match="broken.yaml: not valid YAML"):
        load_config(path)
    with pytest.raises(ConfigError, match="missing.yaml: config file not found"):
        load_config(tmp_path / "missing.yaml")


def test_canonical_params_do_not_depend_on_key_order():
    assert repr(canonical({"b": 1, "a": {"d": 2, "c": 3}})) == repr(canonical({"a": {"c": 3, "d": 2}, "b": 1}))


def test_a_variant_file_starts_from_its_base(tmp_path):
    variant = load_config(REPO / "config" / "prefer_positive.yaml")
    full = load_config(REPO / "config.yaml")
    assert variant["safety"]["prefer_positive_avoider"] is True
    assert variant["output_dir"] == "results/prefer_positive"
    assert {k: v for k, v in variant.items() if k not in ("safety", "output_dir", "mlflow")} == \
        {k: v for k, v in full.items() if k not in ("safety", "output_dir", "mlflow")}
    loop = tmp_path / "loop.yaml"
    loop.write_text("base: loop.yaml\nseed: 1\n")
    with pytest.raises(ConfigError, match="cycle"):
        load_config(loop)
    bad = tmp_path / "bad.yaml"
    bad.write_text("base: ../config.yaml\nvalue_grid: {cfl: 2.0}\n".replace("../config.yaml", str(REPO / "config.yaml")))
    with pytest.raises(ConfigError, match="bad.yaml: config key 'value_grid.cfl'"):
        load_config(bad)


# --- cross-checks that a config cannot mislead silently (issue 14.4) and messages (14.5) -----

MISLEADING = [
    ("t_max not a multiple of dt", {"simulation": {"dt": 0.1, "t_max": 0.14}},
     "'simulation.t_max' and 'simulation.dt'"),
    ("goal radius as large as the start circle", {"vehicle": {"goal_radius": 12.0}},
     "vehicle.goal_radius"),
    ("box wider than half the slot spacing", {"candidates": {"box_xy": 6.0}},
     "candidates.box_xy"),
    ("validation split of one run", {"data": {"runs": {"4": 2, "5": 10000, "6": 10000}}},
     "'data.runs' and 'training.validation_fraction'"),
    ("float seed", {"seed": 7.0}, "seed"),
    ("output_dir at the filesystem root", {"output_dir": "/"}, "output_dir"),
    ("output_dir outside the working directory", {"output_dir": "../elsewhere"}, "output_dir"),
    ("a dotted key from --config a.b=v", {"mlflow.tracking_uri": "sqlite:///x.db"},
     "mlflow.tracking_uri"),
]


def _merged(base, override):
    out = copy.deepcopy(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict) and key != "runs":
            out[key] = _merged(out[key], value)
        elif key == "data":
            out[key] = dict(out[key], **value)
        else:
            out[key] = value
    return out


@pytest.mark.parametrize("label, override, key", MISLEADING, ids=[m[0] for m in MISLEADING])
def test_misleading_config_is_refused_naming_the_keys(good, label, override, key):
    with pytest.raises(ConfigError) as info:
        validate_config(_merged(good, override))
    assert key in str(info.value), str(info.value)


def test_dotted_key_message_gives_the_working_form(good):
    with pytest.raises(ConfigError, match=r"--config 'mlflow=\{tracking_uri: VALUE\}'"):
        validate_config(dict(good, **{"mlflow.tracking_uri": "sqlite:///x.db"}))


def test_an_absolute_output_dir_is_accepted_by_choice(good, tmp_path):
    assert validate_config(dict(good, output_dir=str(tmp_path)))["output_dir"] == str(tmp_path)


def test_duplicate_yaml_keys_are_refused_naming_file_and_key(tmp_path):
    path = tmp_path / "twice.yaml"
    path.write_text((REPO / "config.yaml").read_text() + "\nseed: 8\n")
    with pytest.raises(ConfigError, match=r"twice\.yaml: config key 'seed' is given twice"):
        load_config(path)


def test_empty_and_tabbed_config_files_name_the_file_and_the_remedy(tmp_path):
    empty = tmp_path / "empty.yaml"
    empty.write_text("# nothing here\n")
    with pytest.raises(ConfigError, match=r"empty\.yaml: the config file is empty"):
        load_config(empty)
    tabbed = tmp_path / "tabbed.yaml"
    tabbed.write_text("seed: 7\nvehicle:\n\tgoal_radius: 1.0\n")
    with pytest.raises(ConfigError, match=r"(?s)tabbed\.yaml: not valid YAML.*indent with spaces"):
        load_config(tabbed)
