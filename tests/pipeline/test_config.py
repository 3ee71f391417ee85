"""Config validation: every kind of bad input is rejected with a message naming the key."""

import copy
import re
import sys
from pathlib import Path

import pytest
import yaml

from safeinit.pipeline.config import ConfigError, canonical, load_config, validate_config

from conftest import REPO, SNAKEMAKE  # noqa: E402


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
    ("negative turn-rate disturbance", _set(["value_grid", "disturbance"], {"turn_rate": -0.1}),
     "value_grid.disturbance.turn_rate"),
    ("turn-rate disturbance as large as the turn rate",
     _set(["value_grid", "disturbance"], {"turn_rate": 1.0}), "value_grid.disturbance.turn_rate"),
    ("unknown disturbance", _set(["value_grid", "disturbance"], {"speed": 0.1}),
     "value_grid.disturbance"),
    ("domain misses the danger disk", _set(["value_grid", "y_range"], [-3.0, 3.0]), "value_grid.y_range"),
    ("no runs for an N", _set(["n_vehicles"], [4, 5, 6, 7]), "data.runs"),
    ("evaluation model not trained", _set(["training", "models"], ["logistic"]), "evaluation.model"),
    ("dt above t_max", _set(["simulation", "dt"], 50.0), "simulation.dt"),
    ("confidence of 1", _set(["evaluation", "confidence"], 1.0), "evaluation.confidence"),
    ("zero threads", _set(["simulation", "threads"], 0), "simulation.threads"),
    ("selector model not trained", _set(["training", "models"], ["mlp", "logistic"]),
     "selectors.learned"),
    ("hybrid base not scored", _set(["selectors", "learned"], ["paper_mlp", "mlp"]),
     "selectors.hybrid_base"),
    ("no scenes for an N", _set(["selectors", "scenes", "runs"], {"4": 10, "5": 10}),
     "selectors.scenes.runs"),
    ("unknown robust level", _set(["robust"], {"levels": ["none", "extreme"]}), "robust.levels[1]"),
    ("robust grid for no turn disturbance", _set(["robust"], {"grid_level": "none"}),
     "robust.grid_level"),
    ("no Monte Carlo draws", _set(["robust"], {"mc_draws": 0}), "robust.mc_draws"),
    ("robust selector not trained here", _set(["robust"], {"learned": ["mlp", "set_net"]}),
     "robust.learned"),
    ("robust hybrid base not learned", _set(["robust"], {"learned": ["paper_mlp"]}),
     "robust.hybrid_base"),
    # degenerate values (issue 24, item 7): each names its key
    ("grid too coarse for the danger radius", _set(["value_grid", "n_points"], [3, 3, 3]),
     "value_grid.n_points"),
    ("grid spacing just above R_c / 2 in y", _set(["value_grid", "n_points"], [101, 25, 101]),
     "value_grid.n_points"),
    ("NaN speed", _set(["settings", "v6_r4", "speed"], float("nan")), "settings.v6_r4.speed"),
    ("infinite danger radius", _set(["settings", "v5_r5", "danger_radius"], float("inf")),
     "settings.v5_r5.danger_radius"),
    ("NaN tolerance", _set(["value_grid", "tolerance"], float("nan")), "value_grid.tolerance"),
    ("infinite dt", _set(["simulation", "dt"], float("inf")), "simulation.dt"),
    ("infinite t_max", _set(["simulation", "t_max"], float("inf")), "simulation.t_max"),
    ("negative infinite range", _set(["value_grid", "x_range"], [float("-inf"), 25.0]),
     "value_grid.x_range[0]"),
    ("NaN in a threshold list", _set(["safety", "threshold"], [1.5, float("nan")]),
     "safety.threshold[1]"),
    ("NaN seed (--config seed=nan)", _set(["seed"], float("nan")), "seed"),
    ("hybrid_k above L", _set(["selectors", "hybrid_k"], [2, 12]), "selectors.hybrid_k"),
    ("hybrid_k equal to L (rollout)", _set(["selectors", "hybrid_k"], [10]), "selectors.hybrid_k"),
    ("robust hybrid_k above L", _set(["robust"], {"hybrid_k": [2, 11]}), "robust.hybrid_k"),
    ("zero-shot N trained on", _set(["any_n", "zero_shot_n"], [6, 7]), "any_n.zero_shot_n"),
    ("zero-shot N evaluated", _set(["any_n", "zero_shot_n"], [5]), "any_n.zero_shot_n"),
    ("any-N model beyond twice its N", _set(["any_n", "zero_shot_n"], [13]), "any_n.train_n"),
    ("any-N comparison not trained", _set(["any_n", "compare"], ["nearest"]), "any_n.compare"),
    ("any-N train N of one vehicle", _set(["any_n", "train_n"], [1, 4]), "any_n.train_n[0]"),
    ("any-N no epochs", _set(["any_n", "epochs"], 0), "any_n.epochs"),
    ("any-N training runs with a ranking loss",
     lambda c: c["selectors"]["set_net"].update(loss="listwise", training_runs=False),
     "any_n.training_runs"),
    ("any-N unknown augmentation", _set(["any_n", "augment"], ["flip"]), "any_n.augment[0]"),
    ("set_net training runs with a ranking loss",
     lambda c: c["selectors"]["set_net"].update(training_runs=True, loss="pairwise"),
     "selectors.set_net.training_runs"),
    ("set_net unknown augmentation", _set(["selectors", "set_net", "augment"], ["flip"]),
     "selectors.set_net.augment[0]"),
]


def test_a_robust_experiment_starts_from_the_nominal_world_with_its_selectors(good):
    """Its levels set each world's disturbance, and the nominal experiment's rollout and
    selectors are its reference: a disturbed base, a robust base grid or no selectors are
    refused before any job, naming the key."""
    robust = dict(copy.deepcopy(good), robust={})
    assert validate_config(robust)["robust"]["levels"] == ["none", "low", "medium", "high"]
    for override, key in (({"simulation": {"disturbance": {"level": "low"}}}, "simulation.disturbance"),
                          ({"value_grid": {"disturbance": {"turn_rate": 0.2}}},
                           "value_grid.disturbance.turn_rate"),
                          ({"selectors": None}, "robust")):
        with pytest.raises(ConfigError) as info:
            validate_config(_merged(robust, override))
        assert f"config key '{key}'" in str(info.value), str(info.value)
    assert load_config(REPO / "config" / "robust.yaml")["robust"]["mc_draws"] == 8


@pytest.mark.parametrize("label, mutate, key", BAD, ids=[b[0] for b in BAD])
def test_bad_config_names_the_key(good, label, mutate, key):
    config = copy.deepcopy(good)
    mutate(config)
    with pytest.raises(ConfigError) as info:
        validate_config(config)
    assert f"config key '{key}'" in str(info.value), str(info.value)


def test_selector_checks_name_the_model_and_skip_a_switched_off_section(good):
    config = copy.deepcopy(good)
    config["training"]["models"] = ["mlp", "logistic"]
    with pytest.raises(ConfigError, match=r"'selectors.learned': \['gbm'\] must also be in "
                                          r"training.models"):
        validate_config(config)
    config["selectors"]["learned"] = ["paper_mlp", "mlp", "logistic", "interaction_gbm", "set_net"]
    assert validate_config(config)["selectors"]["learned"][-2] == "interaction_gbm"
    config = copy.deepcopy(good)
    config["training"]["models"] = ["mlp"]
    config["selectors"] = None  # off: its defaults need no gbm
    with pytest.raises(ConfigError, match=r"'any_n.compare': \['set_net', 'paper_mlp', "
                                          r"'interaction_gbm'\] are neither in selectors.learned"):
        validate_config(config)  # set_net_any's per-N comparison needs them
    config["any_n"]["compare"] = ["mlp"]  # a model of training.models is compared without them
    assert validate_config(config)["selectors"] is None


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
    own = ("safety", "output_dir", "mlflow", "protocol_study", "three_vehicle_check", "l_sweep",
           "selectors", "any_n")
    assert {k: v for k, v in variant.items() if k not in own} == \
        {k: v for k, v in full.items() if k not in own}
    # the studies are off in the variant (as in config.yaml, config/studies.yaml turns them on);
    # the selectors and set_net_any are the default experiment's
    assert all(variant[k] is None for k in own[3:]) and all(full[k] is None for k in own[3:6])
    assert full["selectors"] and full["any_n"]
    loop = tmp_path / "loop.yaml"
    loop.write_text(f"base: {loop}\nseed: 1\n")
    with pytest.raises(ConfigError, match="cycle"):
        load_config(loop)
    bad = tmp_path / "bad.yaml"
    bad.write_text("base: ../config.yaml\nvalue_grid: {cfl: 2.0}\n".replace("../config.yaml", str(REPO / "config.yaml")))
    with pytest.raises(ConfigError, match="bad.yaml: config key 'value_grid.cfl'"):
        load_config(bad)


# --------------------------------------------------------------------------------------------
# Which configuration a run uses: Snakemake's merged config over its base, config.yaml by default
# --------------------------------------------------------------------------------------------
def test_a_run_is_its_given_keys_over_its_base_and_config_yaml_by_default(tmp_path):
    from safeinit.pipeline.config import run_config

    full = yaml.safe_load((REPO / "config.yaml").read_text())
    assert run_config({}) == full  # no --configfile, no --config: config.yaml
    assert run_config({"seed": 12})["seed"] == 12  # --config alone overrides config.yaml
    # a --configfile without base: changes its keys over config.yaml; a free mapping replaces
    small = run_config({"seed": 3, "settings": {"only": {"speed": 1.0, "danger_radius": 2.0}}})
    assert small == {**full, "seed": 3, "settings": {"only": {"speed": 1.0, "danger_radius": 2.0}}}
    # base: is relative to the workflow folder (root), not to a file Snakemake no longer names
    studies = run_config({"base": "config/studies.yaml", "seed": 5})
    assert studies["seed"] == 5 and studies["protocol_study"] is not None
    assert studies["value_grid"] == full["value_grid"]
    mine = tmp_path / "mine.yaml"
    mine.write_text("seed: 9\nvehicle: {goal_radius: 2.0}\n")
    chained = run_config({"base": str(mine), "vehicle": {"heading_gain": 3.0}})  # absolute base
    assert chained["seed"] == 9
    assert chained["vehicle"] == {**full["vehicle"], "goal_radius": 2.0, "heading_gain": 3.0}
    # the same chain read from a file, relative to another root
    (tmp_path / "config.yaml").write_text("seed: 1\noutput_dir: elsewhere\n")
    assert run_config({"base": "mine.yaml"}, root=tmp_path) == \
        {"seed": 9, "output_dir": "elsewhere", "vehicle": {"goal_radius": 2.0}}
    assert run_config({"base": None, "seed": 2}, root=tmp_path) == {"seed": 2}  # base: null
    assert run_config({}, root=tmp_path) == {"seed": 1, "output_dir": "elsewhere"}


def test_a_base_that_is_not_there_names_the_key_and_the_folder(tmp_path):
    from safeinit.pipeline.config import run_config

    with pytest.raises(ConfigError, match=r"config key 'base': .*other\.yaml not found; a base is a "
                                          r"path relative to the workflow folder"):
        run_config({"base": "../other.yaml"})
    with pytest.raises(ConfigError, match="config key 'base' must be a path"):
        run_config({"base": 3})
    variant = tmp_path / "variant.yaml"
    variant.write_text("base: ../config.yaml\nseed: 1\n")  # relative to the file: not any more
    with pytest.raises(ConfigError, match=r"variant\.yaml: config key 'base': "):
        load_config(variant, root=tmp_path)
    with pytest.raises(ConfigError, match="variant.yaml: config key 'base': "):
        run_config({"base": str(variant)}, root=tmp_path)


def test_the_workflow_reads_no_snakemake_internals():
    """The rules take the configuration from Snakemake's documented `config` and
    `workflow.basedir` only (no `workflow.config_settings`), and declare no `configfile:` (it
    would merge config.yaml under every --configfile, keeping its other settings). The one
    internal read is the list of --configfile files, for the duplicate-key check alone, through a
    getattr that degrades to no check should Snakemake rename it."""
    import re

    texts = [(REPO / "Snakefile").read_text()] + [f.read_text() for f in (REPO / "workflow" / "rules").glob("*.smk")]
    used = {m for text in texts for m in re.findall(r"(?<![\w/])workflow\.(\w+)", text)}
    assert used == {"basedir"}
    internal = [m for text in texts for m in re.findall(r"getattr\(workflow, \"(\w+)\"[^)]*\)", text)]
    assert internal == ["overwrite_configfiles"]
    assert not any(re.search(r"^\s*configfile\s*:", text, re.M) for text in texts)


def test_a_variant_replaces_free_mappings_and_merges_groups(tmp_path):
    variant = tmp_path / "variant.yaml"
    variant.write_text(f"base: {REPO / 'config.yaml'}\nsettings: {{v6_r4: {{speed: 6.0, danger_radius: 4.0}}}}\n"
                       "n_vehicles: [4]\ndata: {runs: {'4': 10}}\ntraining: {mlp: {hidden_units: {'4': 3}}}\n"
                       "safety: {controller: goal_only}\n")
    config = load_config(variant)
    full = load_config(REPO / "config.yaml")
    assert list(config["settings"]) == ["v6_r4"]  # a free mapping replaces the base's
    assert config["data"] == {"runs": {"4": 10}, "runs_per_shard": full["data"]["runs_per_shard"]}
    assert config["training"]["mlp"] == {**full["training"]["mlp"], "hidden_units": {"4": 3}}
    assert config["safety"] == {**full["safety"], "controller": "goal_only"}  # a group merges


def test_ci_yaml_variant_gives_the_configuration_it_used_to_write_out():
    """config/ci.yaml became a variant (`base:`) plus what differs; tests/data keeps the file
    as it was (every key written out): every key it wrote out has the same validated value in the
    variant, and a key added to the schema since then takes config.yaml's value."""
    from safeinit.pipeline.config import _merge

    snapshot = yaml.safe_load((REPO / "tests/data/ci_written_out.yaml").read_text())
    variant = load_config(REPO / "config" / "ci.yaml")
    full = load_config(REPO / "config.yaml")
    # the snapshot restates every key it knew, so merging it over config.yaml only adds keys the
    # schema gained since; while there are none, this is the snapshot itself
    written_out = validate_config(_merge(full, snapshot))
    assert variant == written_out
    assert "base" in yaml.safe_load((REPO / "config" / "ci.yaml").read_text())


# --------------------------------------------------------------------------------------------
# The schema describes itself; the configuration page's table and the code agree with it
# --------------------------------------------------------------------------------------------
def _schema():
    return yaml.safe_load((REPO / "workflow" / "schemas" / "config.schema.yaml").read_text())


def test_every_schema_key_has_a_description_and_config_yaml_is_the_schemas_defaults():
    from safeinit.pipeline.config_doc import is_group, schema_keys

    schema = _schema()
    keys = list(schema_keys(schema))
    assert len(keys) > 50
    from_defaults, sections_on, nested_off = {}, {}, []
    for key, node in keys:
        assert node.get("description"), f"schema key {key} has no description"
        *parents, last = key.split(".")
        if is_group(schema, node) and "default" in node:
            # a section off by default (null): a study, whose keys' defaults are what turns it
            # on, or a nested one (simulation.disturbance), whose keys' values a level gives
            assert node["default"] is None and "null" in node["type"], key
            target = from_defaults
            for part in parents:
                target = target.setdefault(part, {})
            target[last] = None
            if parents:
                nested_off.append(key + ".")
            continue
        if is_group(schema, node) or "<name>" in key:
            # a group's default is that of its keys; a setting's keys have none of their own
            assert "default" not in node, f"schema key {key}: a group has no default of its own"
            continue
        if any(key.startswith(prefix) for prefix in nested_off):
            # a key of a nested off section: a default of its own or where its value comes from
            assert "default" in node or node.get("x-default"), f"schema key {key}: no default"
            continue
        assert "default" in node, f"schema key {key} has no default"
        off = parents and from_defaults.get(parents[0], {}) is None  # a key of an off section
        target = sections_on if off else from_defaults
        for part in parents:
            target = target.setdefault(part, {})
        target[last] = copy.deepcopy(node["default"])
    assert sorted(sections_on) == ["l_sweep", "learning_curve", "protocol_study", "robust",
                                   "three_vehicle_check"]
    # the configuration made of the schema's defaults is config.yaml, key for key
    assert validate_config(from_defaults) == load_config(REPO / "config.yaml")
    # and config/studies.yaml is config.yaml with the three studies on at their keys' defaults
    studies = {k: v for k, v in sections_on.items() if k not in ("learning_curve", "robust")}
    assert load_config(REPO / "config" / "studies.yaml") == validate_config({**from_defaults, **studies})
    # a section given empty gets its keys' defaults (validate_config fills them from the schema)
    assert validate_config({**from_defaults, "learning_curve": {}})["learning_curve"] == \
        sections_on["learning_curve"]


def test_configuration_page_key_table_is_the_one_printed_from_the_schema():
    from safeinit.pipeline.config_doc import key_table

    table = key_table()
    page = (REPO / "docs" / "configuration.md").read_text()
    assert table in page, "docs/configuration.md is stale: run `python -m safeinit.pipeline.docs_pages`"
    assert page.count("| key | default | meaning |") == 1


def test_schema_enums_are_the_codes_constants():
    from safeinit.sim.assignment import OBJECTIVE_ORDERS
    from safeinit.sim.controller import CONTROLLERS
    from safeinit.features.paper_map import HEADING_ENCODINGS
    from safeinit.reach.hj_solver import SPATIAL_SCHEMES, TIME_SCHEMES
    from safeinit.models import MODEL_KINDS

    props = _schema()["properties"]
    assert props["safety"]["properties"]["controller"]["enum"] == list(CONTROLLERS)
    assert props["safety"]["properties"]["objective_order"]["enum"] == list(OBJECTIVE_ORDERS)
    assert props["value_grid"]["properties"]["spatial_scheme"]["enum"] == list(SPATIAL_SCHEMES)
    assert props["value_grid"]["properties"]["time_scheme"]["enum"] == list(TIME_SCHEMES)
    assert props["features"]["properties"]["heading_encoding"]["enum"] == list(HEADING_ENCODINGS)
    assert props["training"]["properties"]["models"]["items"]["enum"] == list(MODEL_KINDS)
    assert props["evaluation"]["properties"]["model"]["enum"] == list(MODEL_KINDS)
    # the workflow's wildcard for a model file name allows exactly these kinds
    common = (REPO / "workflow" / "rules" / "common.smk").read_text()
    assert f'model=r"{"|".join(MODEL_KINDS)}"' in common


@pytest.mark.slow
def test_a_configfile_plans_only_its_settings_and_config_overrides(tmp_path):
    """Against the pinned Snakemake: a dry run of config/ci.yaml plans only its setting and N, and
    `--config output_dir=...` moves every output."""
    import os
    import subprocess

    snakemake = SNAKEMAKE
    cmd = [str(snakemake), "-s", str(REPO / "Snakefile"), "-d", str(tmp_path), "--cores", "1",
           "--configfile", str(REPO / "config" / "ci.yaml"), "--summary",
           "--config", "output_dir=elsewhere"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300,
                          env=dict(os.environ, MLFLOW_DISABLE_TELEMETRY="true"))
    assert proc.returncode == 0, proc.stderr[-3000:]
    files = [line.split("\t")[0] for line in proc.stdout.splitlines()
             if "\t" in line and not line.startswith("output_file")]
    assert files and all(f.startswith("elsewhere/") for f in files), files[:5]
    assert any("/N3/" in f for f in files)  # ci.yaml's N = 3 ...
    assert not any("v5_r5" in f or "/N6/" in f for f in files)  # ... not config.yaml's setting or N


def test_a_key_given_twice_in_a_configfile_is_refused_naming_the_file_and_lines(tmp_path):
    from safeinit.pipeline.config import check_config_files

    good, twice = tmp_path / "good.yaml", tmp_path / "twice.yaml"
    good.write_text("base: config/ci.yaml\nseed: 1\n")
    twice.write_text("base: config/ci.yaml\ndata:\n  shards: 2\n  shards: 3\n")
    check_config_files([good])
    with pytest.raises(ConfigError, match=r"twice\.yaml: config key 'shards' is given twice in "
                                          r"one mapping \(lines 3 and 4\)"):
        check_config_files([good, twice])


@pytest.mark.slow
def test_a_configfile_with_a_key_given_twice_stops_the_workflow_naming_it(tmp_path):
    """Against the pinned Snakemake, whose own parser of --configfile keeps the last value."""
    import os
    import subprocess

    twice = tmp_path / "twice.yaml"
    twice.write_text(f"base: {REPO / 'config' / 'ci.yaml'}\nseed: 1\nseed: 2\n")
    cmd = [str(SNAKEMAKE), "-s", str(REPO / "Snakefile"), "-d", str(tmp_path / "work"),
           "--cores", "1", "--configfile", str(twice), "--dry-run"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300,
                          env=dict(os.environ, MLFLOW_DISABLE_TELEMETRY="true"))
    assert proc.returncode != 0
    assert f"{twice}: config key 'seed' is given twice" in proc.stdout + proc.stderr


@pytest.mark.slow
def test_config_list_values_plan_those_n(tmp_path):
    """Against the pinned Snakemake (which reads `--config` lists as text): `n_vehicles=[3]` and
    `protocol_study=null` (and `any_n=null`: it trains on N = 3 and 4) over config/ci.yaml plan
    N = 3 only and no protocol study."""
    import os
    import subprocess

    cmd = [str(SNAKEMAKE), "-s", str(REPO / "Snakefile"), "-d", str(tmp_path), "--cores", "1",
           "--configfile", str(REPO / "config" / "ci.yaml"), "--dry-run",
           "--config", "n_vehicles=[3]", "protocol_study=null", "any_n=null"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300,
                          env=dict(os.environ, MLFLOW_DISABLE_TELEMETRY="true"))
    assert proc.returncode == 0, proc.stderr[-3000:]
    plan = proc.stdout + proc.stderr
    assert "evaluate_cells_N3" in plan and "/N3/" in plan, plan[-3000:]
    assert "/N4/" not in plan and "protocol_study/" not in plan and "protocol_study.csv" not in plan


@pytest.mark.slow
def test_a_spawned_job_sees_the_configuration_of_the_main_process(tmp_path):
    """The reason for run_config over Snakemake's `--replace-workflow-config`: a job Snakemake
    spawns (here a `run:` job; on a cluster every job) parses the workflow again with the
    --configfile files and --config entries only (the pinned Snakemake drops the replace flag), so
    the configuration must follow from those alone. With run_config it does: the main process and
    the job see the same configuration, base chain and overrides included."""
    import json
    import os
    import subprocess
    import textwrap

    (tmp_path / "Snakefile").write_text(textwrap.dedent('''
        import json
        from safeinit.pipeline.config import run_config
        chosen = run_config(config, root=workflow.basedir)
        print("MAIN " + json.dumps(chosen, sort_keys=True))
        rule show:
            output: "job.json"
            run:
                with open(output[0], "w") as handle:
                    json.dump(chosen, handle, sort_keys=True)
        ''').lstrip())
    (tmp_path / "config.yaml").write_text("aa: 1\nkept: 1\ndd: {x: 1, y: 1}\n")
    (tmp_path / "middle.yaml").write_text("aa: 2\nonly_in_middle: 2\n")  # over config.yaml
    (tmp_path / "other.yaml").write_text("base: middle.yaml\nbb: 3\n")
    proc = subprocess.run([str(SNAKEMAKE), "--cores", "1", "-d", str(tmp_path), "-s",
                           str(tmp_path / "Snakefile"), "--configfile", str(tmp_path / "other.yaml"),
                           "--config", "cc=4"], capture_output=True, text=True,
                          timeout=300, env=dict(os.environ))
    assert proc.returncode == 0, proc.stderr[-3000:]
    main = json.loads(next(line[5:] for line in proc.stdout.splitlines() if line.startswith("MAIN ")))
    assert main == {"aa": 2, "kept": 1, "dd": {"x": 1, "y": 1}, "only_in_middle": 2, "bb": 3, "cc": 4}
    assert json.loads((tmp_path / "job.json").read_text()) == main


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


# --- degenerate values (issue 24, item 7): refused before any job, naming the key and remedy --

def test_grid_spacing_bound_is_half_the_danger_radius(good):
    """With [-25, 25] and the smallest R_c of 4 m the bound is 2 m: 26 points (2.0 m) pass, 25
    (2.08 m) fail naming the points needed; config/ci.yaml's 31 points (1.67 m) pass."""
    from safeinit.pipeline.config import GRID_SPACINGS_PER_DANGER_RADIUS

    assert GRID_SPACINGS_PER_DANGER_RADIUS == 2
    assert validate_config(_merged(good, {"value_grid": {"n_points": [26, 26, 101]}}))
    with pytest.raises(ConfigError, match=r"'value_grid.n_points': \[25, 25, 101\] .* spacing of "
                                          r"2.08 m, above danger_radius / 2 = 2 m of setting "
                                          r"v6_r4 .* at least 26 points"):
        validate_config(_merged(good, {"value_grid": {"n_points": [25, 25, 101]}}))
    # the bound follows the danger radius: R_c = 5 m alone takes 21 points (2.5 m)
    one = {"v5_r5": good["settings"]["v5_r5"]}
    assert validate_config(dict(copy.deepcopy(good), settings=one,
                                value_grid=dict(good["value_grid"], n_points=[21, 21, 41])))
    assert load_config(REPO / "config" / "ci.yaml")["value_grid"]["n_points"] == [31, 31, 31]


def test_nan_message_names_the_key_and_the_remedy(good):
    config = copy.deepcopy(good)
    config["settings"]["v6_r4"]["speed"] = float("nan")
    with pytest.raises(ConfigError, match=r"^config key 'settings.v6_r4.speed': nan is not a "
                                          r"finite number; write a finite value"):
        validate_config(config)


def test_hybrid_k_message_says_it_would_be_rollout(good):
    with pytest.raises(ConfigError, match=r"'selectors.hybrid_k': \[10\] not below "
                                          r"evaluation.n_candidates = 10; .*k >= L is rollout "
                                          r"itself.*from 1 to 9"):
        validate_config(_merged(good, {"selectors": {"hybrid_k": [10]}}))
    # off sections are not checked: the robust section's own hybrid_k only when it is on
    assert validate_config(_merged(good, {"selectors": {"hybrid_k": [9]}}))


def _environment(tmp_path):
    venv = tmp_path / "venv"
    venv.mkdir()
    (venv / "pyvenv.cfg").write_text("home = /usr/bin\n")
    return venv


OUTPUT_DIRS = [
    ("the workflow folder itself", ".", "is the workflow folder"),
    ("the workflow folder, absolute", str(REPO), "is the workflow folder"),
    ("the package sources", "src", "source folder src/"),
    ("inside the package sources", "src/safeinit/out", "source folder src/"),
    ("the rules", "workflow/out", "source folder workflow/"),
    ("the tests", str(REPO / "tests" / "out"), "source folder tests/"),
    ("the docs", "docs", "source folder docs/"),
    ("this interpreter's environment", str(Path(sys.prefix) / "results"), "Python environment"),
    ("an environment with pyvenv.cfg", lambda tmp: str(_environment(tmp) / "results"),
     "Python environment"),
    ("an existing file", "README.md", "goes through the existing file"),
    ("below an existing file", "README.md/results", "goes through the existing file"),
]


@pytest.mark.parametrize("label, output_dir, message", OUTPUT_DIRS, ids=[o[0] for o in OUTPUT_DIRS])
def test_output_dir_among_sources_environment_or_files_is_refused(good, monkeypatch, tmp_path,
                                                                   label, output_dir, message):
    monkeypatch.chdir(REPO)  # relative output folders are read from the working directory
    output_dir = output_dir(tmp_path) if callable(output_dir) else output_dir
    with pytest.raises(ConfigError, match=r"^config key 'output_dir': .*" + message +
                                          r".*choose a folder of its own, such as results"):
        validate_config(dict(good, output_dir=output_dir))


def test_output_dirs_of_their_own_are_accepted(good, monkeypatch, tmp_path):
    monkeypatch.chdir(REPO)
    for output_dir in ("results", "results/ci", "results/src", "my_results", str(tmp_path / "out")):
        assert validate_config(dict(good, output_dir=output_dir))["output_dir"] == output_dir


UNREADABLE = [
    ("binary", b"\x89PNG\r\n\x1a\n\x00\x00", r"not a text file \(byte 0 is not UTF-8\)"),
    ("NUL byte", b"seed: 7\x00\n", r"not valid YAML \(character 8: unacceptable character #x0000"),
    ("python tag", b"seed: !!python/object/apply:os.system ['true']\n",
     r"not valid YAML \(line 1, column 7: .*python/object/apply.*tags such as !!python"),
    ("tab indent", b"vehicle:\n\tgoal_radius: 1.0\n",
     r"not valid YAML \(line 2, column 1: .*indent with spaces"),
    ("a list", b"- 1\n- 2\n", r"the top level must be a mapping"),
    ("only a comment", b"# nothing\n", r"the config file is empty"),
]


@pytest.mark.parametrize("label, content, message", UNREADABLE, ids=[u[0] for u in UNREADABLE])
def test_unreadable_config_file_names_the_file_in_one_line(tmp_path, label, content, message):
    """Read as --configfile-like files by load_config, and as `--config base=FILE` by
    run_config (which Snakemake's own parser of --configfile never sees: docs/operations.md)."""
    from safeinit.pipeline.config import run_config

    path = tmp_path / "mine.yaml"
    path.write_bytes(content)
    for read in (lambda: load_config(path), lambda: run_config({"base": str(path)})):
        with pytest.raises(ConfigError) as info:
            read()
        text = str(info.value)
        assert text.startswith(f"{path}: ") and "\n" not in text, text
        assert re.search(message, text), text


def test_command_line_lists_and_nulls_are_read_as_a_file_gives_them():
    """Snakemake's --config reads a list or mapping with YAML's BaseLoader (every scalar text);
    run_config reads those scalars as a config file would where the schema wants no text, so
    `n_vehicles=[3,4]` means [3, 4]; text stays text where the schema wants text."""
    from snakemake.cli import parse_config

    from safeinit.pipeline.config import run_config

    given = parse_config(["base=config/ci.yaml", "n_vehicles=[3]", "protocol_study=null",
                          "safety={threshold: [1.5, 3.0]}",
                          "settings={v6_r4: {speed: 6.0, danger_radius: 4}}",
                          "mlflow={experiment: 2021}"])
    assert given["n_vehicles"] == ["3"] and given["protocol_study"] == "null"  # as Snakemake hands them
    config = validate_config(run_config(given))
    assert config["n_vehicles"] == [3] and config["protocol_study"] is None
    assert config["safety"]["threshold"] == [1.5, 3.0]
    assert config["settings"] == {"v6_r4": {"speed": 6.0, "danger_radius": 4}}
    assert config["mlflow"]["experiment"] == "2021"  # a name stays text
    with pytest.raises(ConfigError, match=r"config key 'value_grid.n_points'"):
        validate_config(run_config(parse_config(["base=config/ci.yaml",
                                                 "value_grid={n_points: [3, 3, 3]}"])))
    # non-finite numbers are refused by key, whichever way they are written
    for entry, message in (("seed=nan", r"config key 'seed': nan is not a finite number"),
                           ("settings={v6_r4: {speed: .inf, danger_radius: 4}}",
                            r"'settings.v6_r4.speed': inf is not a finite number"),
                           ("settings={v6_r4: {speed: nan, danger_radius: 4}}",
                            r"'settings.v6_r4.speed': 'nan' is not of type 'number' \(not a finite")):
        with pytest.raises(ConfigError, match=message):
            validate_config(run_config(parse_config(["base=config/ci.yaml", entry])))
    # what a YAML file reads as text stays text, with the remedy
    with pytest.raises(ConfigError, match=r"'value_grid.tolerance': '1e-3' .*write it with a "
                                          r"decimal point"):
        validate_config(run_config(parse_config(["base=config/ci.yaml",
                                                 "value_grid={tolerance: 1e-3}"])))


def test_a_quoted_number_in_a_file_is_refused_with_the_remedy(good):
    with pytest.raises(ConfigError, match=r"'evaluation.n_runs': '200' is not of type 'integer' "
                                          r"\(a number in quotes: write 200 without quotes\)"):
        validate_config(_merged(good, {"evaluation": {"n_runs": "200"}}))


# --- changing N (issue 23, item 6): one command writes the variant -------------------------

def test_n_vehicles_variant_extends_every_per_n_table(tmp_path):
    """The variant of config.yaml for N = 4..10 keeps the listed entries, gives a new N the entry
    of the largest listed N below it, validates, and loads back as a variant file; its data.runs
    are config/large_n.yaml's (hidden units there grow by hand)."""
    from safeinit.pipeline.config import n_vehicles_variant

    text = n_vehicles_variant(REPO / "config.yaml", range(4, 11), output_dir="results/n4_10")
    path = tmp_path / "n4_10.yaml"
    path.write_text(text)
    variant, full = load_config(path), load_config(REPO / "config.yaml")
    large_n = load_config(REPO / "config" / "large_n.yaml")
    assert variant["n_vehicles"] == list(range(4, 11))
    assert variant["data"]["runs"] == large_n["data"]["runs"]
    assert variant["training"]["mlp"]["hidden_units"] == \
        {**full["training"]["mlp"]["hidden_units"], **{str(n): 20 for n in range(7, 11)}}
    assert variant["selectors"]["scenes"]["runs"] == {str(n): 2000 for n in range(4, 11)}
    assert variant["output_dir"] == "results/n4_10"
    assert variant["mlflow"]["tracking_uri"] == "sqlite:///results/n4_10/mlflow/mlflow.db"
    # everything else is the base's
    own = ("n_vehicles", "data", "training", "selectors", "output_dir", "mlflow")
    assert {k: v for k, v in variant.items() if k not in own} == \
        {k: v for k, v in full.items() if k not in own}
    assert variant["training"]["gbm"] == full["training"]["gbm"]
    # a smaller N takes the smallest listed entry; an off section (selectors: null) is left out
    small = yaml.safe_load(n_vehicles_variant(REPO / "config" / "large_n.yaml", [3, 4]))
    assert small["data"]["runs"] == {"3": 5000, "4": 5000} and "selectors" not in small
    assert small["base"] == "config/large_n.yaml"


def test_n_vehicles_variant_refuses_an_n_the_configuration_cannot_take():
    from safeinit.pipeline.config import n_vehicles_variant

    with pytest.raises(ConfigError, match=r"config key 'n_vehicles\[0\]': 1 is less than"):
        n_vehicles_variant(REPO / "config.yaml", [1, 4])


def test_config_command_checks_a_file_and_prints_a_variant(tmp_path, capsys):
    from safeinit.pipeline.config import main

    assert main([str(REPO / "config" / "ci.yaml")]) == 0
    assert "valid (output_dir results/ci, settings v6_r4, N = [3, 4])" in capsys.readouterr().out
    bad = tmp_path / "bad.yaml"
    bad.write_text("value_grid: {n_points: [3, 3, 3]}\n")
    assert main([str(bad)]) == 1
    assert "Invalid configuration: " in capsys.readouterr().err
    assert main([str(REPO / "config" / "ci.yaml"), "--n-vehicles", "3", "4", "5"]) == 0
    out = yaml.safe_load(capsys.readouterr().out)
    assert out["n_vehicles"] == [3, 4, 5] and out["data"]["runs"]["5"] == 300


def test_an_environment_that_holds_the_workflow_folder_does_not_refuse_its_outputs(tmp_path):
    """A checkout under a system prefix (/usr/src/app under /usr): its outputs are allowed; an
    environment beside the workflow folder, or inside it, is refused."""
    from safeinit.pipeline.config import _check_output_dir

    outer = _environment(tmp_path)  # tmp/venv with pyvenv.cfg
    workflow = outer / "app"
    (workflow / ".venv").mkdir(parents=True)
    (workflow / ".venv" / "pyvenv.cfg").write_text("home = /usr/bin\n")
    beside = tmp_path / "other"
    beside.mkdir()
    (beside / "pyvenv.cfg").write_text("home = /usr/bin\n")
    _check_output_dir(str(workflow / "results"), root=workflow)
    for refused in (workflow / ".venv" / "results", beside / "results"):
        with pytest.raises(ConfigError, match="lies in the Python environment"):
            _check_output_dir(str(refused), root=workflow)
