# Step 3: a classifier of success per (setting, N, model), then its MLflow run and registered
# version. Training is plain compute (cluster-friendly); writing to the MLflow store happens in
# local rules after a store-creation rule, so no two processes ever create the database at once.
localrules:
    mlflow_store,
    track_training,


rule mlflow_store:
    output:
        marker=f"{OUT}/mlflow/store.json",
    log:
        f"{OUT}/logs/mlflow_store.log",
    benchmark:
        f"{OUT}/benchmarks/mlflow_store.tsv"
    params:
        tracking_uri=config["mlflow"]["tracking_uri"],
        experiment=config["mlflow"]["experiment"],
    conda:
        CONDA_ENV
    script:
        "../scripts/mlflow_store.py"


for _kind in MODEL_SUFFIX:

    rule:
        name:
            f"train_{_kind}"
        input:
            shards=lambda w: shard_files(w.setting, w.n),
        output:
            model=f"{OUT}/models/{{setting}}/N{{n}}/{_kind}{MODEL_SUFFIX[_kind]}",
            report=f"{OUT}/models/{{setting}}/N{{n}}/{_kind}.json",
        log:
            f"{OUT}/logs/train/{{setting}}/N{{n}}/{_kind}.log",
        benchmark:
            f"{OUT}/benchmarks/train/{{setting}}/N{{n}}/{_kind}.tsv"
        params:
            kind=_kind,
            seed=config["seed"],
            training=lambda w, kind=_kind: training_params(kind, w.n),
            heading_encoding=config["features"]["heading_encoding"],
            reference=config["features"].get("reference", "midway"),
            code=code_hash(*TRAIN_CODE, "training"),
        threads: config["training"]["mlp"]["torch_threads"]
        conda:
            CONDA_ENV
        script:
            "../scripts/train.py"


rule track_training:
    input:
        store=rules.mlflow_store.output.marker,
        model=lambda w: model_file(w.setting, w.n, w.model),
        report=f"{OUT}/models/{{setting}}/N{{n}}/{{model}}.json",
    output:
        info=f"{OUT}/models/{{setting}}/N{{n}}/{{model}}.mlflow.json",
    log:
        f"{OUT}/logs/track_training/{{setting}}/N{{n}}/{{model}}.log",
    benchmark:
        f"{OUT}/benchmarks/track_training/{{setting}}/N{{n}}/{{model}}.tsv"
    params:
        tracking_uri=config["mlflow"]["tracking_uri"],
        experiment=config["mlflow"]["experiment"],
        logged=lambda w: canonical({
            "setting": w.setting, "n_vehicles": int(w.n), "model": w.model,
            "seed": config["seed"], **setting_params(w.setting),
            "training": training_params(w.model, w.n),
            "features": config["features"], "data": {"runs": config["data"]["runs"][w.n]},
            "simulation": simulation_params(w.setting), "value_grid": grid_params(w.setting),
            "scenario": config["scenario"], "candidates": config["candidates"]}),
    conda:
        CONDA_ENV
    script:
        "../scripts/track_training.py"
