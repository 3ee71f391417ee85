# Figures and report tables, gathered by `snakemake --report report.html`.
from safeinit.report.showcase import CHOSEN_STARTS_RUNS, snapshot_fixed_count


report: "../report/workflow.rst"


# Figures are cheap: they run on the submitting node, not as cluster jobs.
localrules:
    report_table,
    report_table_cells,
    report_table_selectors,
    fig_value_grid,
    fig_success,
    figures_n,
    fig_selector_closure,


# The tables of the report as HTML pages (wide ones scroll): the paper's layout beside the paper,
# the cells with intervals and tests, the selectors (where the section is on).
REPORT_TABLES = ("paper_layout", "cells", "selectors")

for _table in REPORT_TABLES:
    _suffix = "" if _table == "paper_layout" else f"_{_table}"  # the paper layout: report_table

    rule:
        name:
            f"report_table{_suffix}"
        input:
            table=f"{OUT}/tables/{{setting}}_{_table}.csv",
        output:
            report(f"{OUT}/report/{{setting}}_{_table}.html", caption=f"../report/{_table}.rst",
                   category="Tables", subcategory="{setting}",
                   labels={"setting": "{setting}", "N": "all",
                           "kind": f"{_table.replace('_', ' ')} table"}),
        log:
            f"{OUT}/logs/report/{{setting}}_{_table}.log",
        benchmark:
            f"{OUT}/benchmarks/report_table{_suffix}/{{setting}}.tsv"
        params:
            table=_table,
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
               category="Value grid", subcategory="{setting}",
               labels={"setting": "{setting}", "N": "all", "kind": "value grid slices"}),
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
               category="Evaluation", subcategory="{setting}",
               labels={"setting": "{setting}", "N": "all", "kind": "success per cell"}),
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


# the four figures of one (setting, N) in one job (one arena for the three that draw vehicles):
# each alone is mostly its start-up
rule figures_n:
    input:
        runs=f"{OUT}/evaluation/{{setting}}/N{{n}}/fixed0.npz",
        runs_fixed=lambda w: cell_file(w.setting, int(w.n), snapshot_fixed_count(int(w.n)), "npz"),
        grid=f"{OUT}/value_grids/{{setting}}.npz",
        reports=lambda w: [f"{OUT}/models/{w.setting}/N{w.n}/{m}.json"
                           for m in config["training"]["models"]],
        selector_reports=lambda w: [selector_files(w.setting, w.n, s)[f"{s}_N{w.n}_report"]
                                    for s in TRACKED_SELECTORS],
    output:
        chosen_starts=report(f"{OUT}/figures/{{setting}}/N{{n}}/chosen_starts.png",
                             caption="../report/chosen_starts.rst", category="Evaluation",
                             subcategory="{setting}",
                             labels={"setting": "{setting}", "N": "{n}", "kind": "chosen starts"}),
        snapshots=report(f"{OUT}/figures/{{setting}}/N{{n}}/snapshots.png",
                         caption="../report/snapshots.rst", category="Controller",
                         subcategory="{setting}",
                         labels={"setting": "{setting}", "N": "{n}", "kind": "snapshots, N_fixed = 0"}),
        snapshots_fixed=report(f"{OUT}/figures/{{setting}}/N{{n}}/snapshots_fixed.png",
                               caption="../report/snapshots_fixed.rst", category="Controller",
                               subcategory="{setting}",
                               labels={"setting": "{setting}", "N": "{n}",
                                       "kind": "snapshots, N_fixed > 0"}),
        roc=report(f"{OUT}/figures/{{setting}}/N{{n}}/roc.png", caption="../report/roc.rst",
                   category="Classifier", subcategory="{setting}",
                   labels={"setting": "{setting}", "N": "{n}", "kind": "ROC"}),
    log:
        f"{OUT}/logs/figures/{{setting}}/N{{n}}.log",
    benchmark:
        f"{OUT}/benchmarks/figures/{{setting}}/N{{n}}.tsv"
    params:
        n_runs=CHOSEN_STARTS_RUNS,
        n_fixed=lambda w: snapshot_fixed_count(int(w.n)),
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
               category="Selectors",
               labels={"setting": "all", "N": "all", "kind": "gap closed per cell"}),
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
