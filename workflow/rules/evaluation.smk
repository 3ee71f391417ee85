# Step 4: learned against random choice per (setting, N, N_fixed) and tables per setting (their
# MLflow evaluation runs: tracking.smk).


localrules:
    tables,


# One job per (setting, N) for all its N_fixed cells: a cell's simulations take about a second, a
# job's start-up (interpreter, numba, torch, the model) several. Outputs cannot depend on a
# wildcard, so each N of the config gets its rule, evaluate_cells_N<n>; every cell keeps its files.
for _n in NS:

    rule:
        name:
            f"evaluate_cells_N{_n}"
        input:
            grid=f"{OUT}/value_grids/{{setting}}.npz",
            model=lambda w, n=_n: model_file(w.setting, n, config["evaluation"]["model"]),
        output:
            metrics=[cell_file("{setting}", _n, f) for f in range(_n)],
            timing=[cell_file("{setting}", _n, f, "timing.json") for f in range(_n)],
            runs=[cell_file("{setting}", _n, f, "npz") for f in range(_n)],
        log:
            f"{OUT}/logs/evaluate/{{setting}}/N{_n}.log",
        benchmark:
            f"{OUT}/benchmarks/evaluate/{{setting}}/N{_n}.tsv"
        params:
            n_vehicles=_n,
            evaluation=evaluation_params(),
            simulation=lambda w: simulation_params(w.setting),
            scenario=scenario_params(),
            grid=lambda w: grid_params(w.setting),
            code=script_code("evaluate_cells.py"),
        threads: config["simulation"]["threads"]
        conda:
            CONDA_ENV
        script:
            "../scripts/evaluate_cells.py"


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
