"""Rule train_<model>: fit one classifier of one (setting, N) and save it with a report."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit.datasets.run_shards import read_dataset  # noqa: E402
from safeinit.core.io import write_json_atomic  # noqa: E402
from safeinit.models.kinds import save_model  # noqa: E402
from safeinit.core.specs import TrainingSpec  # noqa: E402
from safeinit.models.training import train_classifier  # noqa: E402


def main(logger):
    w = snakemake.wildcards
    n = int(w.n)
    spec = TrainingSpec.from_params(snakemake.params.training)
    df = read_dataset(snakemake.input.shards, n)
    seed = spec.model_seed(w.setting, n)
    logger.info("training %s for %s N=%d on %d runs (success rate %.3f)", spec.kind, w.setting, n,
                len(df), df["label"].mean())
    model, report = train_classifier(df, n, spec.kind, spec.training_config(),
                                     spec.heading_encoding, seed, reference=spec.reference)
    save_model(model, snakemake.output.model, history=report["history"])
    report["setting"] = w.setting
    write_json_atomic(snakemake.output.report, report)
    v = report["validation"]
    logger.info("validation AUC %.3f, accuracy %.3f, Brier %.4f; trained in %.1f s", v["auc"],
                v["accuracy"], v["brier"], report["train_time_s"])


run_logged(snakemake, "train", main)
