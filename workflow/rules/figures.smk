# Figures and report tables, gathered by `snakemake --report report.html`.
from safeinit.report.showcase import CHOSEN_STARTS_RUNS


report: "../report/workflow.rst"


# Figures are cheap: they run on the submitting node, not as cluster jobs.
localrules:
    report_table,
    fig_value_grid,
    fig_success,
    figures_n,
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
        code=script_code("report_table.py"),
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
        code=script_code("figures.py"),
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
        code=script_code("figures.py"),
    conda:
        CONDA_ENV
    script:
        "../scripts/figures.py"


# the three figures of one (setting, N) in one job: each alone is mostly its start-up
rule figures_n:
    input:
        runs=f"{OUT}/evaluation/{{setting}}/N{{n}}/fixed0.npz",
        grid=f"{OUT}/value_grids/{{setting}}.npz",
        reports=lambda w: [f"{OUT}/models/{w.setting}/N{w.n}/{m}.json"
                           for m in config["training"]["models"]],
    output:
        chosen_starts=report(f"{OUT}/figures/{{setting}}/N{{n}}/chosen_starts.png",
                             caption="../report/chosen_starts.rst", category="Evaluation",
                             subcategory="{setting}"),
        snapshots=report(f"{OUT}/figures/{{setting}}/N{{n}}/snapshots.png",
                         caption="../report/snapshots.rst", category="Controller",
                         subcategory="{setting}"),
        roc=report(f"{OUT}/figures/{{setting}}/N{{n}}/roc.png", caption="../report/roc.rst",
                   category="Classifier", subcategory="{setting}"),
    log:
        f"{OUT}/logs/figures/{{setting}}/N{{n}}.log",
    benchmark:
        f"{OUT}/benchmarks/figures/{{setting}}/N{{n}}.tsv"
    params:
        n_runs=CHOSEN_STARTS_RUNS,
        simulation=lambda w: simulation_params(w.setting),
        grid=lambda w: grid_params(w.setting),
        code=script_code("figures.py"),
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
        code=script_code("figures.py"),
    conda:
        CONDA_ENV
    script:
        "../scripts/figures.py"
