"""Rule track_training: record a training job in MLflow and register its model version."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit.io import read_json, write_json_atomic  # noqa: E402
from safeinit.models import load_model  # noqa: E402
from safeinit.tracking import log_training_run  # noqa: E402


def main(logger):
    w, p = snakemake.wildcards, snakemake.params
    report = read_json(snakemake.input.report)
    model = load_model(snakemake.input.model)
    name = f"safeinit-{w.setting}-N{w.n}-{w.model}"
    info = log_training_run(
        p.tracking_uri, p.experiment, run_name=f"train {w.setting} N{w.n} {w.model}",
        params=p.logged, history=report["history"], metrics={"val": report["validation"],
                                                             "train_time_s": report["train_time_s"]},
        dataset_info=report["dataset"], model=model, model_file=snakemake.input.model,
        registered_name=name, tags={"safeinit.setting": w.setting, "safeinit.n_vehicles": w.n})
    info["validation"] = report["validation"]
    write_json_atomic(snakemake.output.info, info)
    logger.info("MLflow run %s, registered %s version %s", info["run_id"], name, info["model_version"])


run_logged(snakemake, "track_training", main)
