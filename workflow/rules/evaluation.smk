# Step 4: learned against random choice per (setting, N, N_fixed) and tables per setting (their
# MLflow evaluation runs: tracking.smk).


localrules:
    tables,


rule evaluate_cell:
    input:
        grid=f"{OUT}/value_grids/{{setting}}.npz",
        model=lambda w: model_file(w.setting, w.n, config["evaluation"]["model"]),
    output:
        metrics=f"{OUT}/evaluation/{{setting}}/N{{n}}/fixed{{fixed}}.json",
        timing=f"{OUT}/evaluation/{{setting}}/N{{n}}/fixed{{fixed}}.timing.json",
        runs=f"{OUT}/evaluation/{{setting}}/N{{n}}/fixed{{fixed}}.npz",
    log:
        f"{OUT}/logs/evaluate/{{setting}}/N{{n}}/fixed{{fixed}}.log",
    benchmark:
        f"{OUT}/benchmarks/evaluate/{{setting}}/N{{n}}/fixed{{fixed}}.tsv"
    params:
        seed=config["seed"],
        evaluation=canonical(config["evaluation"]),
        simulation=lambda w: simulation_params(w.setting),
        scenario=canonical({**config["scenario"], **config["candidates"]}),
        heading_encoding=config["features"]["heading_encoding"],
        reference=config["features"].get("reference", "midway"),
        code=script_code("evaluate_cell.py"),
    threads: config["simulation"]["threads"]
    conda:
        CONDA_ENV
    script:
        "../scripts/evaluate_cell.py"


rule tables:
    input:
        metrics=lambda w: [cell_file(w.setting, n, f) for n, f in cells(w.setting)],
        timing=lambda w: [cell_file(w.setting, n, f, "timing.json") for n, f in cells(w.setting)],
    output:
        paper_layout=f"{OUT}/tables/{{setting}}_paper_layout.csv",
        cells=f"{OUT}/tables/{{setting}}_cells.csv",
        comparison=f"{OUT}/tables/{{setting}}_comparison.csv",
        timing=f"{OUT}/tables/{{setting}}_online_timing.csv",
    log:
        f"{OUT}/logs/tables/{{setting}}.log",
    benchmark:
        f"{OUT}/benchmarks/tables/{{setting}}.tsv"
    params:
        n_vehicles=NS,
        code=script_code("tables.py"),
    conda:
        CONDA_ENV
    script:
        "../scripts/tables.py"
