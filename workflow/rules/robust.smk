# Selectors under model mismatch (docs/method.md, "Selectors under uncertainty"; config/robust.yaml):
# for every disturbance level of robust.levels, training data and scenes simulated in that world,
# the learned selectors trained on them, the evaluation cells simulated again there (scoring draw,
# Monte Carlo draws, robust grid), every selector scored; a robust value grid per setting; the
# three-vehicle check per level and grid. Everything under {OUT}/robust/. The nominal world's
# selectors and cells are the nominal experiment's (rules of selectors.smk and evaluation.smk).


localrules:
    robust_tables,


rule robust_value_grid:
    output:
        grid=f"{OUT}/robust/value_grids/{{setting}}.npz",
    log:
        f"{OUT}/logs/robust/value_grid/{{setting}}.log",
    benchmark:
        f"{OUT}/benchmarks/robust/value_grid/{{setting}}.tsv"
    params:
        grid=lambda w: robust_grid_params(w.setting),
        code=script_code("value_grid.py"),
    threads: config["value_grid"]["threads"]
    priority: 30  # (as value_grid)
    conda:
        CONDA_ENV
    script:
        "../scripts/value_grid.py"


rule robust_data_shard:
    input:
        grid=f"{OUT}/value_grids/{{setting}}.npz",
    output:
        shard=f"{OUT}/robust/{{level}}/data/{{setting}}/N{{n}}/shard{{shard}}.parquet",
    log:
        f"{OUT}/logs/robust/{{level}}/data/{{setting}}/N{{n}}/shard{{shard}}.log",
    benchmark:
        f"{OUT}/benchmarks/robust/{{level}}/data/{{setting}}/N{{n}}/shard{{shard}}.tsv"
    params:
        seed=config["seed"],
        runs=shard_range,
        simulation=lambda w: level_simulation_params(w.setting, w.level),
        scenario=training_scenario_params(),
        grid=lambda w: grid_params(w.setting),
        code=script_code("data_shard.py"),
    threads: config["simulation"]["threads"]
    priority: 20  # (as data_shard)
    conda:
        CONDA_ENV
    script:
        "../scripts/data_shard.py"


rule robust_scene_shard:
    input:
        grid=f"{OUT}/value_grids/{{setting}}.npz",
    output:
        shard=f"{OUT}/robust/{{level}}/scenes/{{setting}}/N{{n}}/scenes{{shard}}.npz",
    log:
        f"{OUT}/logs/robust/{{level}}/scenes/{{setting}}/N{{n}}/scenes{{shard}}.log",
    benchmark:
        f"{OUT}/benchmarks/robust/{{level}}/scenes/{{setting}}/N{{n}}/scenes{{shard}}.tsv"
    params:
        seed=config["seed"],
        scenes=scene_range,
        n_candidates=config["evaluation"]["n_candidates"],
        simulation=lambda w: level_simulation_params(w.setting, w.level),
        scenario=scenario_params(),
        grid=lambda w: grid_params(w.setting),
        code=script_code("scene_shard.py"),
    threads: config["simulation"]["threads"]
    priority: 20  # (as data_shard)
    conda:
        CONDA_ENV
    script:
        "../scripts/scene_shard.py"

for _name in ROBUST_LEARNED:

    rule:
        name:
            f"robust_train_selector_{_name}"
        input:
            shards=lambda w, name=_name: robust_shard_files(w.level, w.setting, w.n)
            if selector_kind(name).trains_on_runs(SELECTORS) else [],
            scenes=lambda w: robust_scene_files(w.level, w.setting, w.n),
            grid=f"{OUT}/value_grids/{{setting}}.npz",
        output:
            model=f"{OUT}/robust/{{level}}/selectors/{{setting}}/N{{n}}/{_name}{SELECTOR_SUFFIX[_name]}",
            report=f"{OUT}/robust/{{level}}/selectors/{{setting}}/N{{n}}/{_name}.json",
        log:
            f"{OUT}/logs/robust/{{level}}/train_selector/{{setting}}/N{{n}}/{_name}.log",
        benchmark:
            f"{OUT}/benchmarks/robust/{{level}}/train_selector/{{setting}}/N{{n}}/{_name}.tsv"
        params:
            selector=_name,
            seed=config["seed"],
            setting=lambda w: setting_params(w.setting),
            grid=lambda w: grid_params(w.setting),
            config=lambda w, name=_name: SelectorSpec.from_config(name, config, w.n).to_params(),
            conflict_level=max(config["safety"]["threshold"]),
            code=script_code("train_selector.py"),
        threads: config["training"]["mlp"]["torch_threads"]
        priority: selector_kind(_name).priority
        conda:
            CONDA_ENV
        script:
            "../scripts/train_selector.py"

# one job per (level, setting, N) for all its N_fixed cells (as evaluate_cells_N<n>)
for _n in NS:

    rule:
        name:
            f"robust_cells_N{_n}"
        input:
            grid=f"{OUT}/value_grids/{{setting}}.npz",
            robust_grid=f"{OUT}/robust/value_grids/{{setting}}.npz",
            nominal=[cell_file("{setting}", _n, f, "npz") for f in range(_n)],
        output:
            cells=[robust_cell_file("{level}", "{setting}", _n, f) for f in range(_n)],
        log:
            f"{OUT}/logs/robust/{{level}}/cells/{{setting}}/N{_n}.log",
        benchmark:
            f"{OUT}/benchmarks/robust/{{level}}/cells/{{setting}}/N{_n}.tsv"
        params:
            n_vehicles=_n,
            seed=config["seed"],
            mc_draws=ROBUST["mc_draws"],
            simulation=lambda w: level_simulation_params(w.setting, w.level),
            scenario=scenario_params(),
            grid=lambda w: grid_params(w.setting),
            robust_grid=lambda w: robust_grid_params(w.setting),
            code=script_code("robust_cells.py"),
        threads: config["simulation"]["threads"]
        conda:
            CONDA_ENV
        script:
            "../scripts/robust_cells.py"


rule robust_score:
    input:
        unpack(robust_score_inputs),
    output:
        scores=f"{OUT}/robust/{{level}}/scores/{{setting}}.json",
    log:
        f"{OUT}/logs/robust/{{level}}/score/{{setting}}.log",
    benchmark:
        f"{OUT}/benchmarks/robust/{{level}}/score/{{setting}}.tsv"
    params:
        n_vehicles=NS,
        selectors=canonical(SELECTORS),
        robust=canonical(ROBUST),
        features=canonical(config["features"]),
        nominal_simulation=lambda w: simulation_params(w.setting),
        simulation=lambda w: level_simulation_params(w.setting, w.level),
        grid=lambda w: grid_params(w.setting),
        confidence=config["evaluation"]["confidence"],
        code=script_code("robust_score.py"),
    threads: 1
    conda:
        CONDA_ENV
    script:
        "../scripts/robust_score.py"


rule robust_three_vehicle_check:
    input:
        grids=expand(f"{OUT}/value_grids/{{setting}}.npz", setting=SETTINGS),
        robust_grids=expand(f"{OUT}/robust/value_grids/{{setting}}.npz", setting=SETTINGS),
    output:
        table=f"{OUT}/tables/robust_three_vehicle_check.csv",
    log:
        f"{OUT}/logs/robust/three_vehicle_check.log",
    benchmark:
        f"{OUT}/benchmarks/robust/three_vehicle_check.tsv"
    params:
        seed=config["seed"],
        settings=SETTINGS,
        levels=ROBUST_LEVELS,
        simulation={s: simulation_params(s) for s in SETTINGS},
        level_simulation={s: {lv: level_simulation_params(s, lv) for lv in ROBUST_LEVELS}
                          for s in SETTINGS},
        scenario=scenario_params(),
        grid={s: grid_params(s) for s in SETTINGS},
        robust_grid={s: robust_grid_params(s) for s in SETTINGS},
        check=robust_three_vehicle_params(),
        code=script_code("robust_three_vehicle_check.py"),
    threads: config["simulation"]["threads"]
    conda:
        CONDA_ENV
    script:
        "../scripts/robust_three_vehicle_check.py"


rule robust_tables:
    input:
        scores=[f"{OUT}/robust/{lv}/scores/{s}.json" for lv in ROBUST_LEVELS for s in SETTINGS],
    output:
        table=f"{OUT}/tables/robust_selectors.csv",
        timing=f"{OUT}/tables/robust_online_timing.csv",
        grid=f"{OUT}/tables/robust_grid.csv",
        figure=f"{OUT}/figures/robust_levels.png",
    log:
        f"{OUT}/logs/robust/tables.log",
    benchmark:
        f"{OUT}/benchmarks/robust/tables.tsv"
    params:
        levels=ROBUST_LEVELS,
        confidence=config["evaluation"]["confidence"],
        code=script_code("robust_tables.py"),
    conda:
        CONDA_ENV
    script:
        "../scripts/robust_tables.py"
