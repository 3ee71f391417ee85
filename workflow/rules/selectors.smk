# Selectors (docs/method.md, "Selectors"): other ways to choose among a cell's candidates, scored
# on the outcomes rule evaluate_cell already stored (nothing is re-simulated). Learned selectors
# trained here (paper_mlp, interaction_gbm) get a rule per (setting, N, selector); mlp / logistic /
# gbm are the files of the rules train_<model>. One scoring job per setting writes the table.
from safeinit.selectors import (LEARNED_SELECTORS, MODEL_SELECTORS, SELECTOR_SUFFIX,
                                TRAINED_SELECTORS, selector_config)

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
INTERACTION_CODE = ("interaction", "dynamics")


def selector_files(setting, n, name):
    """{key: path} of one learned selector's fitted state (model file, and report if trained here)."""
    if name in TRAINED_SELECTORS:
        base = f"{OUT}/selectors/{setting}/N{n}/{name}"
        return {f"{name}_N{n}": base + SELECTOR_SUFFIX[name], f"{name}_N{n}_report": base + ".json"}
    return {f"{name}_N{n}": model_file(setting, n, name)}


def score_selectors_inputs(wildcards):
    files = {"grid": f"{OUT}/value_grids/{wildcards.setting}.npz"}
    for n in NS:
        for name in SELECTORS["learned"]:
            files.update(selector_files(wildcards.setting, n, name))
        for f in range(n):
            files[f"cell_N{n}_f{f}"] = cell_file(wildcards.setting, n, f, "npz")
    return files


def selector_targets():
    return [f"{OUT}/tables/{s}_selectors.csv" for s in SETTINGS]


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


for _name in TRAINED_SELECTORS:

    rule:
        name:
            f"train_selector_{_name}"
        input:
            shards=lambda w: shard_files(w.setting, w.n),
            grid=f"{OUT}/value_grids/{{setting}}.npz",
        output:
            model=f"{OUT}/selectors/{{setting}}/N{{n}}/{_name}{SELECTOR_SUFFIX[_name]}",
            report=f"{OUT}/selectors/{{setting}}/N{{n}}/{_name}.json",
        log:
            f"{OUT}/logs/train_selector/{{setting}}/N{{n}}/{_name}.log",
        benchmark:
            f"{OUT}/benchmarks/train_selector/{{setting}}/N{{n}}/{_name}.tsv"
        params:
            selector=_name,
            seed=config["seed"],
            setting=lambda w: setting_params(w.setting),
            config=lambda w, name=_name: selector_params(name, w.n),
            conflict_level=max(config["safety"]["threshold"]),
            code=code_hash(*SELECTOR_CODE, "training",
                           *(INTERACTION_CODE if _name == "interaction_gbm" else ())),
        threads: config["training"]["mlp"]["torch_threads"]
        script:
            "../scripts/train_selector.py"


rule score_selectors:
    input:
        unpack(score_selectors_inputs),
    output:
        table=f"{OUT}/tables/{{setting}}_selectors.csv",
        timing=f"{OUT}/tables/{{setting}}_selectors_online_timing.csv",
    log:
        f"{OUT}/logs/score_selectors/{{setting}}.log",
    benchmark:
        f"{OUT}/benchmarks/score_selectors/{{setting}}.tsv"
    params:
        n_vehicles=NS,
        selectors=canonical(SELECTORS),
        trained=list(TRAINED_SELECTORS),
        feature_map=canonical({"map": "ccw", "reference": config["features"].get("reference", "midway"),
                               "heading_encoding": config["features"]["heading_encoding"]}),
        simulation=lambda w: simulation_params(w.setting),
        confidence=config["evaluation"]["confidence"],
        code=code_hash(*SELECTOR_CODE, *INTERACTION_CODE, *SIM_CODE, "selector_tables"),
    threads: 1
    script:
        "../scripts/score_selectors.py"
