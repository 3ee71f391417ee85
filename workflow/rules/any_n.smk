# One selector for any team size (section any_n; docs/method.md "One selector for any N";
# safeinit.evaluation.any_n): set_net_any trained once per setting on the scene data of every N
# of any_n.train_n (rule scene_shard, for N outside n_vehicles too), scored on every evaluation
# cell and on zero-shot cells of N it never saw (zero_shot_cells_N<n>: simulated, never trained
# on); one table per setting and one figure.


localrules:
    any_n_figure,


rule train_set_net_any:
    input:
        unpack(any_n_training_inputs),
    output:
        model=f"{OUT}/selectors/{{setting}}/set_net_any.pt",
        report=f"{OUT}/selectors/{{setting}}/set_net_any.json",
    log:
        f"{OUT}/logs/train_set_net_any/{{setting}}.log",
    benchmark:
        f"{OUT}/benchmarks/train_set_net_any/{{setting}}.tsv"
    params:
        seed=config["seed"],
        setting=lambda w: setting_params(w.setting),
        grid=lambda w: grid_params(w.setting),
        any_n=canonical(ANY_N),
        selectors=canonical(any_n_sections(SELECTORS)),
        validation_fraction=config["training"]["validation_fraction"],
        code=script_code("train_set_net_any.py"),
    threads: config["training"]["mlp"]["torch_threads"]
    priority: 16  # the longest training: first
    conda:
        CONDA_ENV
    script:
        "../scripts/train_set_net_any.py"


# One job per (setting, N) for all its N_fixed cells, as evaluate_cells_N<n>.
for _n in ANY_N["zero_shot_n"]:

    rule:
        name:
            f"zero_shot_cells_N{_n}"
        input:
            grid=f"{OUT}/value_grids/{{setting}}.npz",
        output:
            runs=[zero_shot_cell_file("{setting}", _n, f) for f in range(_n)],
        log:
            f"{OUT}/logs/zero_shot_cells/{{setting}}/N{_n}.log",
        benchmark:
            f"{OUT}/benchmarks/zero_shot_cells/{{setting}}/N{_n}.tsv"
        params:
            n_vehicles=_n,
            evaluation=evaluation_params(),
            simulation=lambda w: simulation_params(w.setting),
            scenario=scenario_params(),
            grid=lambda w: grid_params(w.setting),
            code=script_code("zero_shot_cells.py"),
        threads: config["simulation"]["threads"]
        conda:
            CONDA_ENV
        script:
            "../scripts/zero_shot_cells.py"


rule any_n_table:
    input:
        unpack(any_n_table_inputs),
    output:
        table=f"{OUT}/tables/{{setting}}_any_n.csv",
        timing=f"{OUT}/tables/{{setting}}_any_n_online_timing.csv",
    log:
        f"{OUT}/logs/any_n_table/{{setting}}.log",
    benchmark:
        f"{OUT}/benchmarks/any_n_table/{{setting}}.tsv"
    params:
        n_vehicles=NS,
        any_n=canonical(ANY_N),
        selectors=canonical(SELECTORS),
        features=canonical(config["features"]),
        confidence=config["evaluation"]["confidence"],
        code=script_code("any_n_table.py"),
    threads: 1
    conda:
        CONDA_ENV
    script:
        "../scripts/any_n_table.py"


rule any_n_figure:
    input:
        tables=[f"{OUT}/tables/{s}_any_n.csv" for s in SETTINGS],
    output:
        figure=report(f"{OUT}/figures/any_n_closure.png", caption="../report/any_n_closure.rst",
                      category="Selectors",
                      labels={"setting": "all", "N": "all", "kind": "set_net_any: gap closed per N"}),
    log:
        f"{OUT}/logs/any_n_figure.log",
    params:
        settings=SETTINGS,
        code=script_code("any_n_figure.py"),
    conda:
        CONDA_ENV
    script:
        "../scripts/any_n_figure.py"


# MLflow: one training run and registered model per setting, `safeinit-<setting>-set_net_any`
# (its description lists the N it was trained on); a rerun finds its run by its key.
localrules:
    track_set_net_any,


rule track_set_net_any:
    input:
        store=rules.mlflow_store.output.marker,
        model=f"{OUT}/selectors/{{setting}}/set_net_any.pt",
        report=f"{OUT}/selectors/{{setting}}/set_net_any.json",
        table=f"{OUT}/tables/{{setting}}_any_n.csv",
        scenes=lambda w: [f for n in ANY_N["train_n"] for f in scene_files(w.setting, n)],
    output:
        info=f"{OUT}/selectors/{{setting}}/set_net_any.mlflow.json",
    log:
        f"{OUT}/logs/track_set_net_any/{{setting}}.log",
    params:
        tracking_uri=config["mlflow"]["tracking_uri"],
        experiment=config["mlflow"]["experiment"],
        output_dir=output_folder,
        setting_values=lambda w: setting_params(w.setting),
        logged=lambda w: canonical({"setting": w.setting, "selector": "set_net_any",
                                    "seed": config["seed"], **setting_params(w.setting),
                                    "any_n": ANY_N,
                                    "selectors": any_n_sections(SELECTORS)}),
        code=script_code("track_set_net_any.py"),
    conda:
        CONDA_ENV
    script:
        "../scripts/track_set_net_any.py"
