"""The typed stage specs (safeinit.core.specs): built from the config, round trip through a rule's
params, refuse bad params by name; a value grid is checked against its GridSpec."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from safeinit.core import specs
from safeinit.pipeline.config import load_config
from safeinit.core.io import DataFileError
from safeinit.core.specs import (EvaluationSpec, GridSpec, ScenarioSpec, SimulationSpec, SpecError,
                            TrainingSpec)

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def config():
    return load_config(ROOT / "config.yaml")


def all_specs(config):
    yield GridSpec.from_config(config, "v6_r4")
    yield SimulationSpec.from_config(config, "v5_r5")
    yield ScenarioSpec.from_config(config)
    yield ScenarioSpec.from_config(config).for_training()
    yield EvaluationSpec.from_config(config)
    for kind in config["training"]["models"]:
        yield TrainingSpec.from_config(config, kind, 5)


def test_round_trip_through_params(config):
    import json

    for spec in all_specs(config):
        params = spec.to_params()
        assert json.loads(json.dumps(params)) == params  # plain JSON, as Snakemake stores it
        assert type(spec).from_params(params) == spec
        assert type(spec).from_params(params).to_params() == params


def test_missing_unknown_and_bad_keys_are_named(config):
    params = SimulationSpec.from_config(config, "v6_r4").to_params()
    with pytest.raises(SpecError, match=r"SimulationSpec: params lack key\(s\) \['dt'\]"):
        SimulationSpec.from_params({k: v for k, v in params.items() if k != "dt"})
    with pytest.raises(SpecError, match=r"unknown key\(s\) \['threads'\]"):
        SimulationSpec.from_params({**params, "threads": 2})
    with pytest.raises(SpecError, match="SimulationSpec.speed must be a positive finite number"):
        SimulationSpec.from_params({**params, "speed": -1.0})
    grid = GridSpec.from_config(config, "v6_r4").to_params()
    with pytest.raises(SpecError, match=r"GridSpec: params lack key\(s\) \['n_points'\]"):
        GridSpec.from_params({k: v for k, v in grid.items() if k != "n_points"})
    with pytest.raises(SpecError, match="GridSpec.n_points must be three"):
        GridSpec.from_params({**grid, "n_points": [11, 11]})
    ev = EvaluationSpec.from_config(config).to_params()
    with pytest.raises(SpecError, match="EvaluationSpec.n_runs must be a positive integer"):
        EvaluationSpec.from_params({**ev, "n_runs": 0})
    with pytest.raises(SpecError, match="no setting 'v9_r9'"):
        GridSpec.from_config(config, "v9_r9")


def test_specs_mirror_the_kernel_parameter_objects(config):
    from safeinit.sim.scenarios import ScenarioParams
    from safeinit.sim.simulator import SimulationParams

    for spec, cls in ((SimulationSpec.from_config(config, "v6_r4"), SimulationParams),
                      (ScenarioSpec.from_config(config), ScenarioParams)):
        assert [f.name for f in dataclasses.fields(spec)] == [f.name for f in dataclasses.fields(cls)]
    sim = SimulationParams.from_spec(SimulationSpec.from_config(config, "v6_r4"))
    assert sim == SimulationParams.from_config(config, "v6_r4")
    assert (sim.speed, sim.danger_radius, sim.thresholds) == (6.0, 4.0, (1.5,))
    assert ScenarioParams.from_spec(ScenarioSpec.from_config(config)) == ScenarioParams.from_config(config)
    jittered = ScenarioSpec.from_config(config).replace(protocol="jittered")
    assert jittered.for_training().protocol == "region"


def test_stage_configs_are_what_the_package_functions_take(config):
    tr = TrainingSpec.from_config(config, "mlp", 5)
    assert tr.training_config() == {"validation_fraction": 0.2, "mlp": {
        **config["training"]["mlp"], "hidden_units": {"5": 15}}}
    assert TrainingSpec.from_config(config, "gbm", 4).training_config()["gbm"] == \
        config["training"]["gbm"]
    assert EvaluationSpec.from_config(config).evaluation_config() == config["evaluation"]
    kwargs = GridSpec.from_config(config, "v5_r5").solve_kwargs()
    assert kwargs["speed"] == 5.0 and kwargs["options"].n_points == (101, 101, 101)
    assert "threads" not in kwargs
    # every field of the grid spec reaches the solver: the pair's four, the rest as options
    solver = {f.name for f in dataclasses.fields(specs.SolverOptions)}
    pair = {"speed", "danger_radius", "max_turn_rate", "disturbance"}
    assert solver | pair == {f.name for f in dataclasses.fields(GridSpec)}
    assert set(kwargs) == pair | {"options"}
    assert kwargs["disturbance"] == specs.GridDisturbance() and kwargs["disturbance"].is_zero


def test_training_seeds_and_registered_names():
    from safeinit.models import MODEL_KINDS
    from safeinit.core.seeding import STAGE_TRAINING, integer_seed
    from safeinit.selection.registry import LEARNED_SELECTORS, selector_seed

    # the frozen seed keys are the model kinds' positions (the models' bytes depend on them)
    assert list(specs.MODEL_SEED_KEYS) == list(MODEL_KINDS)
    assert specs.training_seed(7, "v6_r4", 3, "gbm") == integer_seed(7, STAGE_TRAINING, "v6_r4", 3, 2)
    assert selector_seed(7, "v6_r4", 3, "interaction_gbm") == integer_seed(
        7, STAGE_TRAINING, "v6_r4", 3, 100 + LEARNED_SELECTORS.index("interaction_gbm"))
    seeds = {specs.training_seed(7, "v6_r4", 3, k) for k in MODEL_KINDS}
    seeds |= {selector_seed(7, "v6_r4", 3, s) for s in LEARNED_SELECTORS}
    assert len(seeds) == len(MODEL_KINDS) + len(LEARNED_SELECTORS)
    with pytest.raises(SpecError, match="no training seed for model kind 'svm'"):
        specs.training_seed(7, "v6_r4", 3, "svm")
    assert specs.registered_model_name("v6_r4", 4, "mlp") == "safeinit-v6_r4-N4-mlp"


def test_load_value_grid_checks_the_spec(tmp_path, small_value_grid):
    from safeinit.reach.value_grid import load_value_grid, save_value_grid

    m = small_value_grid.metadata
    spec = GridSpec(**{f.name: m[f.name] for f in dataclasses.fields(GridSpec)
                       if f.name != "time_limit" and f.name in m}, time_limit=40.0)  # nominal: no disturbance
    path = tmp_path / "grid.npz"
    save_value_grid(path, small_value_grid)
    grid = load_value_grid(path, expected=spec)
    np.testing.assert_array_equal(grid.values, small_value_grid.values)
    assert load_value_grid(path, expected=spec.replace(time_limit=80.0)) is not None  # not recorded
    with pytest.raises(DataFileError, match=r"grid.npz: value grid does not match its spec "
                                            r"\(danger_radius: file has 4.0, spec has 5.0\)"):
        load_value_grid(path, expected=spec.replace(danger_radius=5.0))
    wrong = spec.replace(n_points=(31, 31, 31), spatial_scheme="weno5")
    with pytest.raises(DataFileError, match="n_points: file has .*; spatial_scheme: file has"):
        load_value_grid(path, expected=wrong)


def test_cell_files_round_trip_and_refuse_foreign_arrays(tmp_path):
    from safeinit.evaluation.cell_files import RUN_ARRAYS, read_cell_runs, write_cell
    from safeinit.core.io import read_json

    rng = np.random.default_rng(0)
    runs = {"original_states": rng.random((4, 3, 3)), "goals": rng.random((4, 3, 2)),
            "candidates": rng.random((4, 5, 3, 3)), "fixed_mask": np.zeros((4, 3), bool),
            "probabilities": rng.random((4, 5)), "success": np.ones((4, 5), bool),
            "violations": np.zeros((4, 5), np.int64), "timeout": np.zeros((4, 5), bool),
            "learned_choice": np.zeros(4, np.int64), "random_choice": np.ones(4, np.int64)}
    paths = {k: tmp_path / f"fixed0.{k}" for k in ("metrics", "timing", "runs")}
    paths["runs"] = tmp_path / "fixed0.npz"
    write_cell(paths, {"n_fixed": 0}, {"online_time_s": 0.1}, runs)
    back = read_cell_runs(paths["runs"])
    assert list(back) == list(RUN_ARRAYS)
    for k in RUN_ARRAYS:
        np.testing.assert_array_equal(back[k], runs[k])
    assert read_json(paths["metrics"]) == {"n_fixed": 0}
    assert list(read_cell_runs(paths["runs"], ["success"])) == ["success"]
    with pytest.raises(DataFileError, match="lacks arrays \\['timeout'\\]"):
        write_cell(paths, {}, {}, {k: v for k, v in runs.items() if k != "timeout"})
    with pytest.raises(DataFileError, match="disagree in shape"):
        write_cell(paths, {}, {}, {**runs, "success": np.ones((4, 6), bool)})


LIGHT_SCRIPT = """
import os, sys
import safeinit.core.specs, safeinit.evaluation.cell_files, safeinit.report.showcase, safeinit.evaluation.statistics, safeinit.evaluation.checks
import safeinit.core.io, safeinit.report.tables
tables = sorted(m for m in ("torch", "scipy", "numba") if m in sys.modules)
import safeinit.datasets.run_shards, safeinit.sim.simulator, safeinit.evaluation.cells, safeinit.report.figures, safeinit.studies.candidate_sweep
import safeinit.studies.protocol, safeinit.studies.three_vehicle, safeinit.selection.selectors, safeinit.tracking
import safeinit.reach.value_grid, safeinit.reach.hj_solver
no_model = "torch" in sys.modules
import safeinit.models, safeinit.models.training
baselines = "torch" in sys.modules
import safeinit.models.mlp
print(tables, no_model, baselines, os.environ["ATEN_CPU_CAPABILITY"], "torch" in sys.modules)
"""


def test_rules_without_a_torch_model_import_no_torch():
    """Start-up: the table modules import neither torch, scipy nor numba, the simulation and
    figure modules no torch, the models and training modules no torch either (the baselines need
    none); the network's module loads torch, after the kernel pin (_portable)."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", LIGHT_SCRIPT], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["[]", "False", "False", "default", "True"], out


def test_study_specs_are_their_sections_and_refuse_an_off_study():
    """The study rules' params are their specs' to_params(), and for config/studies.yaml those
    are the sections as written (a rebuild reruns no study job for the change to specs)."""
    from safeinit.core.specs import CandidateSweepSpec, ThreeVehicleCheckSpec, canonical

    config = load_config(ROOT / "config" / "studies.yaml")
    check = ThreeVehicleCheckSpec.from_config(config)
    assert check.to_params() == canonical(config["three_vehicle_check"])
    assert ThreeVehicleCheckSpec.from_params(check.to_params()) == check
    assert check.variants["levels"]["safety"]["threshold"] == (1.5, 3.0)
    sweep = CandidateSweepSpec.from_config(config)
    assert sweep.to_params() == canonical(config["l_sweep"]) and sweep.sizes == (1, 2, 5, 10, 20, 50)
    off = load_config(ROOT / "config.yaml")
    with pytest.raises(SpecError, match="config key 'l_sweep' is None: the study is off"):
        CandidateSweepSpec.from_config(off)
    with pytest.raises(SpecError, match="CandidateSweepSpec.sizes must be positive integers"):
        CandidateSweepSpec(sizes=(0, 2), n_runs=5)
    with pytest.raises(SpecError, match="ThreeVehicleCheckSpec.runs must be a positive integer"):
        check.replace(runs=0)
    with pytest.raises(SpecError, match="params lack key"):
        ThreeVehicleCheckSpec.from_params({"runs": 3})
