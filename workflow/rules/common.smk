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
PROTOCOL_STUDY = {"n_runs": 1000, "protocols": ["region", "jittered", "box_jitter"],
                  **config.get("protocol_study", {})}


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
TRAIN_CODE = ("features", "models", "datasets", "io", "seeding")
EVAL_CODE = SIM_CODE + ("features", "models", "evaluation")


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
    targets += [f"{OUT}/tables/protocol_study.csv", f"{OUT}/figures/protocol_study.png"]
    targets += selector_targets()  # workflow/rules/selectors.smk
    return targets
