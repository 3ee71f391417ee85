# Figures and report tables, gathered by `snakemake --report report.html`.
FIG_RUNS = 3  # runs shown in the chosen-starts figure


report: "../report/workflow.rst"


# Figures are cheap: they run on the submitting node, not as cluster jobs.
localrules:
    report_table,
    fig_value_grid,
    fig_success,
    fig_chosen_starts,
    fig_snapshots,
    fig_roc,
    fig_selector_closure,


rule report_table:
    input:
        paper_layout=f"{OUT}/tables/{{setting}}_paper_layout.csv",
    output:
        report(f"{OUT}/report/{{setting}}_paper_layout.html", caption="../report/paper_layout.rst",
               category="Tables", subcategory="{setting}"),
    log:
        f"{OUT}/logs/report/{{setting}}_paper_layout.log",
    benchmark:
        f"{OUT}/benchmarks/report_table/{{setting}}.tsv"
    params:
        code=code_hash("report_tables", "evaluation", "io"),
    conda:
        CONDA_ENV
    script:
        "../scripts/report_table.py"


rule fig_value_grid:
    input:
        grid=f"{OUT}/value_grids/{{setting}}.npz",
    output:
        report(f"{OUT}/figures/{{setting}}/value_grid.png", caption="../report/value_grid.rst",
               category="Value grid", subcategory="{setting}"),
    log:
        f"{OUT}/logs/figures/{{setting}}/value_grid.log",
    benchmark:
        f"{OUT}/benchmarks/figures/{{setting}}/value_grid.tsv"
    params:
        threshold=max(config["safety"]["threshold"]),
        code=code_hash("figures"),
    conda:
        CONDA_ENV
    script:
        "../scripts/figures.py"


rule fig_success:
    input:
        cells=f"{OUT}/tables/{{setting}}_cells.csv",
    output:
        report(f"{OUT}/figures/{{setting}}/success.png", caption="../report/success.rst",
               category="Evaluation", subcategory="{setting}"),
    log:
        f"{OUT}/logs/figures/{{setting}}/success.log",
    benchmark:
        f"{OUT}/benchmarks/figures/{{setting}}/success.tsv"
    params:
        code=code_hash("figures"),
    conda:
        CONDA_ENV
    script:
        "../scripts/figures.py"


rule fig_chosen_starts:
    input:
        runs=f"{OUT}/evaluation/{{setting}}/N{{n}}/fixed0.npz",
    output:
        report(f"{OUT}/figures/{{setting}}/N{{n}}/chosen_starts.png",
               caption="../report/chosen_starts.rst", category="Evaluation",
               subcategory="{setting}"),
    log:
        f"{OUT}/logs/figures/{{setting}}/N{{n}}/chosen_starts.log",
    benchmark:
        f"{OUT}/benchmarks/figures/{{setting}}/N{{n}}/chosen_starts.tsv"
    params:
        n_runs=FIG_RUNS,
        setting=lambda w: setting_params(w.setting),
        code=code_hash("figures"),
    conda:
        CONDA_ENV
    script:
        "../scripts/figures.py"


rule fig_snapshots:
    input:
        runs=f"{OUT}/evaluation/{{setting}}/N{{n}}/fixed0.npz",
        grid=f"{OUT}/value_grids/{{setting}}.npz",
    output:
        report(f"{OUT}/figures/{{setting}}/N{{n}}/snapshots.png",
               caption="../report/snapshots.rst", category="Controller",
               subcategory="{setting}"),
    log:
        f"{OUT}/logs/figures/{{setting}}/N{{n}}/snapshots.log",
    benchmark:
        f"{OUT}/benchmarks/figures/{{setting}}/N{{n}}/snapshots.tsv"
    params:
        simulation=lambda w: simulation_params(w.setting),
        code=code_hash("figures", *SIM_CODE),
    conda:
        CONDA_ENV
    script:
        "../scripts/figures.py"


rule fig_roc:
    input:
        reports=lambda w: [f"{OUT}/models/{w.setting}/N{w.n}/{m}.json"
                           for m in config["training"]["models"]],
    output:
        report(f"{OUT}/figures/{{setting}}/N{{n}}/roc.png", caption="../report/roc.rst",
               category="Classifier", subcategory="{setting}"),
    log:
        f"{OUT}/logs/figures/{{setting}}/N{{n}}/roc.log",
    benchmark:
        f"{OUT}/benchmarks/figures/{{setting}}/N{{n}}/roc.tsv"
    params:
        code=code_hash("figures"),
    conda:
        CONDA_ENV
    script:
        "../scripts/figures.py"


rule fig_selector_closure:
    input:
        tables=[f"{OUT}/tables/{s}_selectors.csv" for s in SETTINGS],
    output:
        report(f"{OUT}/figures/selector_closure.png", caption="../report/selector_closure.rst",
               category="Selectors"),
    log:
        f"{OUT}/logs/figures/selector_closure.log",
    benchmark:
        f"{OUT}/benchmarks/figures/selector_closure.tsv"
    params:
        settings=list(SETTINGS),
        code=code_hash("figures"),
    conda:
        CONDA_ENV
    script:
        "../scripts/figures.py"
