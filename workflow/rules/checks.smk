# Checks beyond the paper's experiment: the controller's three-vehicle guarantee
# (safeinit.studies.three_vehicle) and the L sweep (safeinit.studies.candidate_sweep).



localrules:
    l_sweep_table,


rule three_vehicle_check:
    input:
        grids=expand(f"{OUT}/value_grids/{{setting}}.npz", setting=SETTINGS),
    output:
        table=f"{OUT}/tables/three_vehicle_check.csv",
    log:
        f"{OUT}/logs/three_vehicle_check.log",
    benchmark:
        f"{OUT}/benchmarks/three_vehicle_check.tsv"
    params:
        seed=config["seed"],
        settings=SETTINGS,
        simulation={s: simulation_params(s) for s in SETTINGS},
        scenario=scenario_params(),
        grid={s: grid_params(s) for s in SETTINGS},
        check=lambda w: ThreeVehicleCheckSpec.from_config(config).to_params(),
        code=script_code("three_vehicle_check.py"),
    threads: config["simulation"]["threads"]
    conda:
        CONDA_ENV
    script:
        "../scripts/three_vehicle_check.py"




# one job per (setting, N) for all its N_fixed: the cells are small, a job's start-up is not
rule l_sweep_cells:
    input:
        grid=f"{OUT}/value_grids/{{setting}}.npz",
        model=lambda w: model_file(w.setting, w.n, config["evaluation"]["model"]),
    output:
        rows=f"{OUT}/l_sweep/{{setting}}/N{{n}}.json",
    log:
        f"{OUT}/logs/l_sweep/{{setting}}/N{{n}}.log",
    benchmark:
        f"{OUT}/benchmarks/l_sweep/{{setting}}/N{{n}}.tsv"
    params:
        seed=config["seed"],
        sweep=lambda w: CandidateSweepSpec.from_config(config).to_params(),
        confidence=config["evaluation"]["confidence"],
        simulation=lambda w: simulation_params(w.setting),
        scenario=scenario_params(),
        grid=lambda w: grid_params(w.setting),
        heading_encoding=config["features"]["heading_encoding"],
        reference=config["features"]["reference"],
        code=script_code("l_sweep_cells.py"),
    threads: config["simulation"]["threads"]
    conda:
        CONDA_ENV
    script:
        "../scripts/l_sweep_cells.py"


rule l_sweep_table:
    input:
        rows=expand(f"{OUT}/l_sweep/{{{{setting}}}}/N{{n}}.json", n=NS),
    output:
        table=f"{OUT}/tables/{{setting}}_l_sweep.csv",
        figure=report(f"{OUT}/figures/{{setting}}/l_sweep.png", caption="../report/l_sweep.rst",
                      category="L sweep", subcategory="{setting}",
                      labels={"setting": "{setting}", "N": "all", "kind": "L sweep"}),
    log:
        f"{OUT}/logs/l_sweep/{{setting}}/table.log",
    benchmark:
        f"{OUT}/benchmarks/l_sweep_table/{{setting}}.tsv"
    params:
        code=script_code("l_sweep_table.py"),
    conda:
        CONDA_ENV
    script:
        "../scripts/l_sweep_table.py"
