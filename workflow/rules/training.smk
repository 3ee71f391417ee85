# Step 3: a classifier of success per (setting, N, model). Training is plain compute
# (cluster-friendly); its MLflow runs and registered versions are written by the local rule
# track_setting (tracking.smk) after the store-creation rule below, so no two processes ever
# create the database at once.
MODEL_SUFFIX = {"mlp": ".pt", "logistic": ".skops", "gbm": ".skops"}


def model_file(setting, n, kind):
    return f"{OUT}/models/{setting}/N{n}/{kind}{MODEL_SUFFIX[kind]}"


def training_params(kind, n):
    """Only what shapes a (kind, N) model: another N's hidden size reruns nothing here."""
    tr = config["training"]
    section = dict(tr[kind])
    if kind == "mlp":
        section["hidden_units"] = {str(n): section["hidden_units"][str(n)]}
    return canonical({"validation_fraction": tr["validation_fraction"], kind: section})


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
            code=code_hash(*TRAIN_CODE, "training"),
        threads: config["training"]["mlp"]["torch_threads"]
        script:
            "../scripts/train.py"
