# Shared helpers: config validation before any job, code hashes, file-name helpers.
import hashlib
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(workflow.basedir) / "src"))

from safeinit.config import ConfigError, canonical, run_config, validate_config

# --configfile replaces config.yaml (it is not merged into it), a file may start from another with
# `base: <path>`, and --config key=value overrides last: safeinit.config.run_config says why this
# is done here and not by Snakemake's --replace-workflow-config.
try:
    _validated = validate_config(run_config(workflow.overwrite_configfiles,
                                            workflow.config_settings.config,
                                            default=Path(workflow.basedir) / "config.yaml"))
except ConfigError as _error:
    sys.exit(f"Invalid configuration: {_error}")
config.clear()
config.update(_validated)

OUT = config["output_dir"]
SETTINGS = sorted(config["settings"])
NS = sorted(config["n_vehicles"])
PKG = Path(workflow.basedir) / "src" / "safeinit"
# protocol study (workflow/rules/protocol_study.smk); the section is optional, these are its defaults
# (null in a variant: not part of `all`)
PROTOCOL_STUDY_ON = config.get("protocol_study", {}) is not None
PROTOCOL_STUDY = {"n_runs": 1000, "protocols": ["region", "jittered", "box_jitter"],
                  **(config.get("protocol_study") or {})}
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


def code_hash(*modules):
    """Content hash of package modules a rule's result depends on: an edit reruns that rule,
    a touch does not (a hash in params, not an mtime input)."""
    digest = hashlib.sha256()
    for name in modules:
        digest.update(name.encode())
        digest.update((PKG / f"{name}.py").read_bytes())
    return digest.hexdigest()[:16]


# Module dependencies of each stage (the modules that stage imports and what they import).
GRID_CODE = ("dynamics", "hj_solver", "value_grid", "io")
SIM_CODE = ("dynamics", "value_grid", "io", "assignment", "controller", "simulator", "scenarios",
            "seeding", "datasets")
TRAIN_CODE = ("features", "models", "_torch_env", "datasets", "io", "seeding")
EVAL_CODE = SIM_CODE + ("features", "models", "_torch_env", "evaluation")


def setting_params(setting):
    s = config["settings"][setting]
    return canonical({"speed": s["speed"], "danger_radius": s["danger_radius"]})


def grid_params(setting):
    grid = {k: v for k, v in config["value_grid"].items() if k != "threads"}
    return canonical({**grid, **setting_params(setting),
                      "max_turn_rate": config["vehicle"]["max_turn_rate"]})


def simulation_params(setting):
    sim = {k: v for k, v in config["simulation"].items() if k != "threads"}
    return canonical({**setting_params(setting), "vehicle": config["vehicle"],
                      "simulation": sim, "safety": config["safety"]})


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
    tr = config["training"]
    section = dict(tr[kind])
    if kind == "mlp":
        section["hidden_units"] = {str(n): section["hidden_units"][str(n)]}
    return canonical({"validation_fraction": tr["validation_fraction"], kind: section})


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
                    f"{OUT}/report/{setting}_paper_layout.html"]
        for n in NS:
            targets += [f"{OUT}/figures/{setting}/N{n}/chosen_starts.png",
                        f"{OUT}/figures/{setting}/N{n}/snapshots.png",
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
from safeinit.selectors import (LEARNED_SELECTORS, MODEL_SELECTORS, SELECTOR_SUFFIX,
                                TRAINED_SELECTORS, selector_config)

# (null in a variant: not part of `all`)
SELECTORS_ON = config.get("selectors", {}) is not None
SELECTORS = selector_config(config)
_missing = [s for s in SELECTORS["learned"]
            if s in MODEL_SELECTORS and s not in config["training"]["models"]]
if _missing:
    sys.exit(f"Invalid configuration: config key 'selectors.learned': {_missing} must also be in "
             f"training.models (they are its trained models)")
if SELECTORS["hybrid_base"] not in SELECTORS["learned"]:
    sys.exit(f"Invalid configuration: config key 'selectors.hybrid_base': "
             f"{SELECTORS['hybrid_base']!r} is not in selectors.learned")
SELECTOR_CODE = TRAIN_CODE + ("selectors", "evaluation", "value_grid")
# the modules only a selector on the interaction features imports
INTERACTION_CODE = ("interaction", "dynamics", "tree_scoring")


def selector_files(setting, n, name):
    """{key: path} of one learned selector's fitted state (model file, and report if trained here)."""
    if name in TRAINED_SELECTORS:
        return {f"{name}_N{n}": f"{OUT}/selectors/{setting}/N{n}/{name}{SELECTOR_SUFFIX[name]}",
                f"{name}_N{n}_report": f"{OUT}/selectors/{setting}/N{n}/{name}.json"}
    return {f"{name}_N{n}": model_file(setting, n, name)}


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
    return files


def selector_targets():
    return [f"{OUT}/tables/{s}_selectors.csv" for s in SETTINGS] + [
        f"{OUT}/figures/selector_closure.png"]


def selector_params(name, n):
    """Only what shapes selector ``name`` of N: paper_mlp the paper network (training.mlp, the
    width of this N) and its feature map, interaction_gbm its trees and interaction features."""
    validation = {"validation_fraction": config["training"]["validation_fraction"]}
    if name == "paper_mlp":
        mlp = dict(config["training"]["mlp"])
        mlp["hidden_units"] = {str(n): mlp["hidden_units"][str(n)]}
        return canonical({"training": {**validation, "mlp": mlp},
                          "selectors": {"paper_mlp": SELECTORS["paper_mlp"]}})
    return canonical({"training": validation,
                      "selectors": {k: SELECTORS[k] for k in ("interaction", "interaction_gbm")}})
