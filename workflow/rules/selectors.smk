# Selectors (docs/method.md, "Selectors"): other ways to choose among a cell's candidates, scored
# on the outcomes rules evaluate_cells_N<n> already stored (nothing is re-simulated). Every
# selector of the registry (safeinit.selection.registry) that is trained here gets a rule per
# (setting, N, selector); the "model" ones are the files of the rules train_<model>. One scoring
# job per setting writes the table. Scene shards (rule scene_shard): runs drawn as the evaluation
# draws them, every candidate simulated: the training data of the scene selectors and the
# held-out scenes of every trained selector.


rule scene_shard:
    input:
        grid=f"{OUT}/value_grids/{{setting}}.npz",
    output:
        shard=f"{OUT}/scenes/{{setting}}/N{{n}}/scenes{{shard}}.npz",
    log:
        f"{OUT}/logs/scenes/{{setting}}/N{{n}}/scenes{{shard}}.log",
    benchmark:
        f"{OUT}/benchmarks/scenes/{{setting}}/N{{n}}/scenes{{shard}}.tsv"
    params:
        seed=config["seed"],
        scenes=scene_range,
        n_candidates=config["evaluation"]["n_candidates"],
        simulation=lambda w: simulation_params(w.setting),
        scenario=scenario_params(),
        grid=lambda w: grid_params(w.setting),
        code=script_code("scene_shard.py"),
    threads: config["simulation"]["threads"]
    priority: 20  # (as data_shard)
    conda:
        CONDA_ENV
    script:
        "../scripts/scene_shard.py"

for _name in TRAINED_SELECTORS:

    rule:
        name:
            f"train_selector_{_name}"
        input:
            shards=lambda w, name=_name: shard_files(w.setting, w.n)
            if selector_kind(name).trains_on_runs(SELECTORS) else [],
            # every trained selector is judged on the held-out scenes; a scene selector trains on
            # the rest
            scenes=lambda w: scene_files(w.setting, w.n),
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
            grid=lambda w: grid_params(w.setting),
            config=lambda w, name=_name: SelectorSpec.from_config(name, config, w.n).to_params(),
            conflict_level=max(config["safety"]["threshold"]),
            code=script_code("train_selector.py"),
        threads: config["training"]["mlp"]["torch_threads"]
        priority: selector_kind(_name).priority  # the longest training first
        conda:
            CONDA_ENV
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
        features=canonical(config["features"]),
        simulation=lambda w: simulation_params(w.setting),
        grid=lambda w: grid_params(w.setting),
        confidence=config["evaluation"]["confidence"],
        code=script_code("score_selectors.py"),
    threads: 1
    conda:
        CONDA_ENV
    script:
        "../scripts/score_selectors.py"
