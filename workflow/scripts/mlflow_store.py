"""Rule mlflow_store: create the MLflow store and experiment once, claim it for this output folder
(a store another output folder claimed is refused), then write a marker file."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit.core.io import write_json_atomic  # noqa: E402
from safeinit.tracking import config_digest, init_store  # noqa: E402


def main(logger):
    p = snakemake.params
    experiment_id = init_store(p.tracking_uri, p.experiment, output_dir=p.output_dir,
                               config_digest=config_digest(snakemake.config))
    logger.info("MLflow store %s, experiment %r (id %s)", p.tracking_uri, p.experiment, experiment_id)
    write_json_atomic(snakemake.output.marker, {"tracking_uri": p.tracking_uri,
                                                "experiment": p.experiment,
                                                "experiment_id": experiment_id,
                                                "output_dir": p.output_dir})


run_logged(snakemake, "mlflow_store", main)
