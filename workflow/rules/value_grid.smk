# Step 1: the pairwise Hamilton-Jacobi value grid, once per (speed, danger radius) setting.


rule value_grid:
    output:
        grid=f"{OUT}/value_grids/{{setting}}.npz",
    log:
        f"{OUT}/logs/value_grid/{{setting}}.log",
    benchmark:
        f"{OUT}/benchmarks/value_grid/{{setting}}.tsv"
    params:
        grid=lambda w: grid_params(w.setting),
        code=script_code("value_grid.py"),
    threads: config["value_grid"]["threads"]
    priority: 30  # the grids gate everything: first (scheduling only, no result depends on it)
    conda:
        CONDA_ENV
    script:
        "../scripts/value_grid.py"
