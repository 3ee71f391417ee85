# Figures, gathered by `snakemake --report report.html`.
FIG_RUNS = 3  # runs shown in the chosen-starts figure


def figure_targets():
    targets = []
    for setting in SETTINGS:
        targets += [f"{OUT}/figures/{setting}/value_grid.png", f"{OUT}/figures/{setting}/success.png"]
        for n in NS:
            targets += [f"{OUT}/figures/{setting}/N{n}/chosen_starts.png",
                        f"{OUT}/figures/{setting}/N{n}/snapshots.png",
                        f"{OUT}/figures/{setting}/N{n}/roc.png"]
    return targets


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
        code=code_hash("figures"),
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
    script:
        "../scripts/figures.py"
