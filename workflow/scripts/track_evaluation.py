"""Rule track_evaluation: one MLflow run per (setting, N) with every cell and the tables."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit.io import read_json, write_json_atomic  # noqa: E402
from safeinit.tracking import log_evaluation_run  # noqa: E402


def main(logger):
    w, p = snakemake.wildcards, snakemake.params
    model = read_json(snakemake.input.model_info)
    metrics = {}
    for path in snakemake.input.metrics:
        cell = read_json(path)
        metrics[f"fixed{cell['n_fixed']}"] = {k: v for k, v in cell.items()
                                              if k not in ("setting", "n_vehicles", "n_fixed")}
    info = log_evaluation_run(
        p.tracking_uri, p.experiment, run_name=f"evaluate {w.setting} N{w.n}", metrics=metrics,
        artifacts=list(snakemake.input.tables), model_name=model["registered_name"],
        model_version=model["model_version"], params={"evaluation": p.evaluation},
        tags={"safeinit.setting": w.setting, "safeinit.n_vehicles": w.n})
    write_json_atomic(snakemake.output.info, info)
    logger.info("MLflow evaluation run %s (model %s v%s)", info["run_id"],
                model["registered_name"], model["model_version"])


run_logged(snakemake, "track_evaluation", main)
