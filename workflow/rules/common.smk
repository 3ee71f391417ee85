# Shared helpers: config validation before any job, code hashes, file-name helpers.
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(workflow.basedir) / "src"))

from safeinit.core.codedeps import code_hash
from safeinit.pipeline.config import (ConfigError, canonical, check_config_files, run_config,
                                      validate_config)
from safeinit.core.specs import (CandidateSweepSpec, EvaluationSpec, GridSpec, ScenarioSpec,
                                 SimulationSpec, ThreeVehicleCheckSpec, TrainingSpec)

# The run's configuration (safeinit.pipeline.config.run_config): Snakemake's `config` (the
# --configfile files, then --config key=value; the Snakefile declares no `configfile:`) merged
# over the file its `base:` names, config.yaml when it names none.
try:
    # the --configfile files once more, as safeinit reads a config file: Snakemake's parser keeps
    # the last of a key given twice silently (the one read of a Snakemake internal, and only for
    # this check: the configuration itself comes from `config`)
    check_config_files(getattr(workflow, "overwrite_configfiles", None) or ())
    _validated = validate_config(run_config(config, root=workflow.basedir))
except ConfigError as _error:
    sys.exit(f"Invalid configuration: {_error}")
config.clear()
config.update(_validated)

# Before the first job: every numba kernel compiled once into the shared cache (a fresh clone's
# jobs would otherwise compile the same kernels at once); a warm cache costs nothing, and
# SAFEINIT_COMPILE_FIRST=0 skips it (safeinit.pipeline.compile_kernels); the disturbed kernels
# only for a config with a disturbance. Dry runs do not run onstart.
onstart:
    from safeinit.pipeline.compile_kernels import compile_before_jobs, uses_disturbance

    compile_before_jobs(disturbed=uses_disturbance(config))


OUT = config["output_dir"]
SETTINGS = sorted(config["settings"])
NS = sorted(config["n_vehicles"])
PKG = Path(workflow.basedir) / "src" / "safeinit"
SCRIPTS = Path(workflow.basedir) / "workflow" / "scripts"
# protocol study (workflow/rules/protocol_study.smk): its validated section, every key given (the
# schema requires them; config/studies.yaml states the defaults). Null or left out (config.yaml):
# its rules are not even defined (Snakefile)
PROTOCOL_STUDY = config.get("protocol_study")
PROTOCOL_STUDY_ON = PROTOCOL_STUDY is not None
# The software environment of all rules, the pinned pip requirements of environment.txt (path
# relative to workflow/rules/). Each of them declares it with `conda:` then `CONDA_ENV` on the next
# line; a new rule gets the same two lines (snakemake --lint checks).
CONDA_ENV = "../envs/safeinit.yaml"


wildcard_constraints:
    setting="|".join(SETTINGS),
    n=r"\d+",
    shard=r"\d+",
    fixed=r"\d+",
    model=r"mlp|logistic|gbm",
    level=r"none|low|medium|high",


def output_folder(wildcards):
    """The ``output_dir`` param of the rules that write the MLflow store (which records the folder
    it belongs to): a function, as Snakemake's lint asks of a param that prefixes output paths."""
    return OUT


def script_code(script):
    """The ``code=`` param of a rule: the content hash of its script ``workflow/scripts/<script>``,
    the helpers it imports from and every package module it reaches by imports
    (safeinit.core.codedeps.code_hash). An edit reruns exactly the rules that reach the edited file, a
    touch reruns nothing (a hash in params, not an mtime input)."""
    return code_hash(SCRIPTS / script, PKG)


def setting_params(setting):
    s = config["settings"][setting]
    return canonical({"speed": s["speed"], "danger_radius": s["danger_radius"]})


# The stage specs (safeinit.core.specs), built here from the validated config; a rule's params are
# their to_params() and its script rebuilds them with from_params().
def grid_params(setting):
    return GridSpec.from_config(config, setting).to_params()


def simulation_params(setting):
    return SimulationSpec.from_config(config, setting).to_params()


def scenario_params():
    return ScenarioSpec.from_config(config).to_params()


def training_scenario_params():
    """Training data are region draws in every protocol (docs/method.md, "Training data")."""
    return ScenarioSpec.from_config(config).for_training().to_params()


def evaluation_params():
    return EvaluationSpec.from_config(config).to_params()


def n_shards(n):
    return math.ceil(config["data"]["runs"][str(n)] / config["data"]["runs_per_shard"])


def shard_files(setting, n):
    return [f"{OUT}/data/{setting}/N{n}/shard{k:03d}.parquet" for k in range(n_shards(int(n)))]


def all_targets():
    targets = []
    for setting in SETTINGS:
        targets += [f"{OUT}/tables/{setting}_paper_layout.csv", f"{OUT}/tables/{setting}_cells.csv",
                    f"{OUT}/tables/{setting}_comparison.csv"]
        for n in NS:
            targets.append(f"{OUT}/evaluation/{setting}/N{n}/mlflow.json")
            for model in config["training"]["models"]:
                targets.append(f"{OUT}/models/{setting}/N{n}/{model}.mlflow.json")
    targets += figure_targets()
    if PROTOCOL_STUDY_ON:
        targets += [f"{OUT}/tables/protocol_study.csv", f"{OUT}/figures/protocol_study.png"]
    if SELECTORS_ON:
        targets += selector_targets()
    if ROBUST_ON:
        targets += robust_targets()
    if ANY_N_ON:
        targets += any_n_targets()
    return targets


# Helpers of the rule files (snakemake --lint wants functions apart from rules).


# data.smk
def shard_range(wildcards):
    per = config["data"]["runs_per_shard"]
    start = int(wildcards.shard) * per
    return [start, min(start + per, config["data"]["runs"][wildcards.n])]


# training.smk
MODEL_SUFFIX = {"mlp": ".pt", "logistic": ".skops", "gbm": ".skops"}


def model_file(setting, n, kind):
    return f"{OUT}/models/{setting}/N{n}/{kind}{MODEL_SUFFIX[kind]}"


def training_params(kind, n):
    """Only what shapes a (kind, N) model: another N's hidden size reruns nothing here."""
    return TrainingSpec.from_config(config, kind, n).to_params()


# evaluation.smk
def cells(setting):
    return [(n, f) for n in NS for f in range(n)]


def cell_file(setting, n, f, kind="json"):
    return f"{OUT}/evaluation/{setting}/N{n}/fixed{f}.{kind}"


# figures.smk
def figure_targets():
    targets = []
    for setting in SETTINGS:
        targets += [f"{OUT}/figures/{setting}/value_grid.png", f"{OUT}/figures/{setting}/success.png",
                    f"{OUT}/report/{setting}_paper_layout.html", f"{OUT}/report/{setting}_cells.html"]
        for n in NS:
            targets += [f"{OUT}/figures/{setting}/N{n}/chosen_starts.png",
                        f"{OUT}/figures/{setting}/N{n}/snapshots.png",
                        f"{OUT}/figures/{setting}/N{n}/snapshots_fixed.png",
                        f"{OUT}/figures/{setting}/N{n}/roc.png"]
    return targets


# checks.smk
def check_targets():
    """The outputs of the checks that the configuration asks for (its sections present)."""
    targets = []
    if config.get("three_vehicle_check"):
        targets.append(f"{OUT}/tables/three_vehicle_check.csv")
    if config.get("l_sweep"):
        for setting in SETTINGS:
            targets += [f"{OUT}/tables/{setting}_l_sweep.csv",
                        f"{OUT}/figures/{setting}/l_sweep.png"]
    return targets


# selectors.smk
from safeinit.selection.registry import (REFERENCE_SELECTOR, SELECTOR_SUFFIX, TRAINED_SELECTORS,
                                        selector_config)
from safeinit.selection.registry import SelectorSpec, kind as selector_kind

# (null in a variant: not part of `all`)
SELECTORS_ON = config.get("selectors", {}) is not None
SELECTORS = selector_config(config)  # checked against training.models by safeinit.pipeline.config


def selector_files(setting, n, name):
    """{key: path} of one learned selector's fitted state: model file and report if trained here,
    the file of train_<model> for a "model" selector, nothing for an untrained one."""
    if name in TRAINED_SELECTORS:
        return {f"{name}_N{n}": f"{OUT}/selectors/{setting}/N{n}/{name}{SELECTOR_SUFFIX[name]}",
                f"{name}_N{n}_report": f"{OUT}/selectors/{setting}/N{n}/{name}.json"}
    if selector_kind(name).data == "model":
        return {f"{name}_N{n}": model_file(setting, n, name)}
    return {}


def score_selectors_inputs(wildcards):
    files = {"grid": f"{OUT}/value_grids/{wildcards.setting}.npz"}
    for n in NS:
        for name in SELECTORS["learned"]:
            files.update(selector_files(wildcards.setting, n, name))
        for f in range(n):
            files[f"cell_N{n}_f{f}"] = cell_file(wildcards.setting, n, f, "npz")
    return files


# tracking.smk: selectors trained by train_selector_* (the others are the models above) and every selector's
# evaluation over the setting's cells (rows of tables/<setting>_selectors.csv)
TRACKED_SELECTORS = ([s for s in SELECTORS["learned"] if s in TRAINED_SELECTORS]
                     if SELECTORS_ON else [])


def tracked_selector_inputs(wildcards):
    if not SELECTORS_ON:
        return {}
    files = {"selector_table": f"{OUT}/tables/{wildcards.setting}_selectors.csv",
             "selector_timing": f"{OUT}/tables/{wildcards.setting}_selectors_online_timing.csv"}
    files["selector_models"] = [selector_files(wildcards.setting, n, s)[f"{s}_N{n}"]
                                for n in NS for s in TRACKED_SELECTORS]
    files["selector_reports"] = [selector_files(wildcards.setting, n, s)[f"{s}_N{n}_report"]
                                 for n in NS for s in TRACKED_SELECTORS]
    # the value grid: the selectors' feature rows of the registered models' input examples
    files["grid"] = f"{OUT}/value_grids/{wildcards.setting}.npz"
    return files


def selector_targets():
    return [f"{OUT}/tables/{s}_selectors.csv" for s in SETTINGS] + [
        f"{OUT}/report/{s}_selectors.html" for s in SETTINGS] + [
        f"{OUT}/figures/selector_closure.png"]


# scene-grouped selector data (rule scene_shard, safeinit.datasets.scene_shards)


def scene_count(n):
    """Scenes of N: selectors.scenes.runs[N], else any_n.scenes (an N that only trains set_net_any)."""
    runs = SELECTORS["scenes"]["runs"]
    return runs[str(n)] if str(n) in runs else ANY_N["scenes"]


def n_scene_shards(n):
    return math.ceil(scene_count(n) / SELECTORS["scenes"]["runs_per_shard"])


def scene_files(setting, n):
    return [f"{OUT}/scenes/{setting}/N{n}/scenes{k:03d}.npz" for k in range(n_scene_shards(int(n)))]


def scene_range(wildcards):
    scenes = SELECTORS["scenes"]
    start = int(wildcards.shard) * scenes["runs_per_shard"]
    return [start, min(start + scenes["runs_per_shard"], scene_count(wildcards.n))]


# learning curves (workflow/rules/learning_curve.smk; its globals _lc, _LC_* exist when the config
# has a learning_curve section, the only case these are called)


def curve_scene_files(w):
    """The scene shards of a curve point: a scene-data selector's first multiple x
    scenes.runs[N] scenes, any other's first scenes.runs[N] (the held-out scenes)."""
    multiple = int(w.multiple) if selector_kind(w.selector).data == "scenes" else 1
    count = _lc.shards_for(multiple * _LC_SCENE_BASE[int(w.n)], _LC_SCENES["runs_per_shard"])
    return [f"{OUT}/curve_scenes/{w.setting}/N{w.n}/scenes{k:03d}.npz" for k in range(count)]


def curve_run_shards(w):
    """The run shards of a curve point (none for a scene-data selector)."""
    if selector_kind(w.selector).data == "scenes":
        return []
    count = _lc.shards_for(int(w.multiple) * config["data"]["runs"][w.n], _LC_PER)
    return [f"{OUT}/curve_data/{w.setting}/N{w.n}/shard{k:03d}.parquet" for k in range(count)]


# robust.smk (config/robust.yaml): its globals exist whatever the config, so the Snakefile's
# `if ROBUST_ON` and the helpers below read the same section
from safeinit.core.mismatch import level_disturbance

ROBUST = config.get("robust")
ROBUST_ON = ROBUST is not None
ROBUST_LEVELS = list(ROBUST["levels"]) if ROBUST_ON else []
ROBUST_LEARNED = list(ROBUST["learned"]) if ROBUST_ON else []


def level_config(level):
    """The configuration of the world of one disturbance level (``simulation.disturbance``
    the level; ``none``: the nominal configuration itself)."""
    if level == "none":
        return config
    return dict(config, simulation=dict(config["simulation"], disturbance={"level": level}))


def level_simulation_params(setting, level):
    return SimulationSpec.from_config(level_config(level), setting).to_params()


def robust_grid_params(setting):
    """The robust grid's GridSpec: the nominal grid's, solved with the turn-rate bound of
    robust.grid_level on both cars (value_grid.disturbance.turn_rate)."""
    bound = level_disturbance(ROBUST["grid_level"], config["vehicle"]["max_turn_rate"])["d_max"]
    grid = dict(config["value_grid"], disturbance={"turn_rate": bound})
    return GridSpec.from_config(dict(config, value_grid=grid), setting).to_params()


def robust_three_vehicle_params():
    """The check's spec: robust.three_vehicle_runs runs, the configured controller only, the
    eligibility threshold and confidence of three_vehicle_check's defaults."""
    from safeinit.core.schema import section_defaults

    check = section_defaults("three_vehicle_check")
    return ThreeVehicleCheckSpec(runs=ROBUST["three_vehicle_runs"],
                                 start_value_above=check["start_value_above"],
                                 confidence=check["confidence"],
                                 variants={"configured": {}}).to_params()


def robust_shard_files(level, setting, n):
    return [f"{OUT}/robust/{level}/data/{setting}/N{n}/shard{k:03d}.parquet"
            for k in range(n_shards(int(n)))]


def robust_scene_files(level, setting, n):
    return [f"{OUT}/robust/{level}/scenes/{setting}/N{n}/scenes{k:03d}.npz"
            for k in range(n_scene_shards(int(n)))]


def robust_cell_file(level, setting, n, f):
    return f"{OUT}/robust/{level}/cells/{setting}/N{n}/fixed{f}.npz"


def robust_selector_files(level, setting, n, name):
    """{key: path} of selector ``name`` trained in the world of ``level`` (the nominal
    experiment's files for ``none``)."""
    if level == "none":
        return selector_files(setting, n, name)
    return {f"{name}_N{n}": f"{OUT}/robust/{level}/selectors/{setting}/N{n}/{name}"
                            f"{SELECTOR_SUFFIX[name]}",
            f"{name}_N{n}_report": f"{OUT}/robust/{level}/selectors/{setting}/N{n}/{name}.json"}


def robust_score_inputs(wildcards):
    """The grid, every robust cell of (level, setting), and per N each learned selector twice:
    trained in the level's world and (key prefix ``nominal_``) in the nominal one."""
    level, setting = wildcards.level, wildcards.setting
    files = {"grid": f"{OUT}/value_grids/{setting}.npz"}
    for n in NS:
        for name in ROBUST_LEARNED:
            files.update(robust_selector_files(level, setting, n, name))
            files.update({f"nominal_{k}": v for k, v in selector_files(setting, n, name).items()})
        for f in range(n):
            files[f"cell_N{n}_f{f}"] = robust_cell_file(level, setting, n, f)
    return files


def robust_targets():
    return [f"{OUT}/tables/robust_selectors.csv", f"{OUT}/tables/robust_three_vehicle_check.csv"]


# any_n.smk: set_net_any, one set network per setting for any N (safeinit.evaluation.any_n); null
# (the default): its rules are not defined (Snakefile)
from safeinit.selection.scene_training import any_n_sections

ANY_N = config.get("any_n")
ANY_N_ON = ANY_N is not None


def zero_shot_cell_file(setting, n, f):
    return f"{OUT}/any_n/{setting}/N{n}/fixed{f}.npz"


def any_n_run_n():
    """The N whose training shards set_net_any also trains on (any_n.training_runs): those of
    train_n that n_vehicles holds (the only N with training shards)."""
    return [n for n in ANY_N["train_n"] if n in NS] if ANY_N["training_runs"] else []


def any_n_training_inputs(wildcards):
    files = {f"scenes_N{n}": scene_files(wildcards.setting, n) for n in ANY_N["train_n"]}
    files.update({f"runs_N{n}": shard_files(wildcards.setting, n) for n in any_n_run_n()})
    files["grid"] = f"{OUT}/value_grids/{wildcards.setting}.npz"
    return files


def any_n_table_inputs(wildcards):
    setting = wildcards.setting
    files = {"grid": f"{OUT}/value_grids/{setting}.npz",
             "model": f"{OUT}/selectors/{setting}/set_net_any.pt",
             "report": f"{OUT}/selectors/{setting}/set_net_any.json"}
    for n in NS:
        for name in ANY_N["compare"]:
            files.update(selector_files(setting, n, name))
        for f in range(n):
            files[f"cell_N{n}_f{f}"] = cell_file(setting, n, f, "npz")
    for n in ANY_N["zero_shot_n"]:
        for f in range(n):
            files[f"cell_N{n}_f{f}"] = zero_shot_cell_file(setting, n, f)
    return files


def any_n_targets():
    return [f"{OUT}/tables/{s}_any_n.csv" for s in SETTINGS] + [
        f"{OUT}/selectors/{s}/set_net_any.mlflow.json" for s in SETTINGS] + [
        f"{OUT}/figures/any_n_closure.png"]
