# Step 3: a classifier of success per (setting, N, model). Training is plain compute
# (cluster-friendly); its MLflow runs and registered versions are written by the local rule
# track_setting (tracking.smk) after the store-creation rule below, so no two processes ever
# create the database at once.
localrules:
    mlflow_store,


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
        output_dir=output_folder,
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
            training=lambda w, kind=_kind: training_params(kind, w.n),
            code=script_code("train.py"),
        threads: config["training"]["mlp"]["torch_threads"]
        priority: 15 if _kind == "gbm" else 10  # the longest training first
        conda:
            CONDA_ENV
        script:
            "../scripts/train.py"
