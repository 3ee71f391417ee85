"""Rule track_set_net_any: the MLflow training run of one setting's set_net_any and its
registered model (one version per model file), found again by its run key on a rerun."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit import tracking  # noqa: E402
from safeinit.core.io import read_json, write_json_atomic  # noqa: E402
from safeinit.selection.scene_training import any_n_model_description  # noqa: E402

RULE = "track_set_net_any"
SOURCE = "workflow/scripts/track_set_net_any.py"


def main(logger):
    w, p, files = snakemake.wildcards, snakemake.params, snakemake.input
    setting = w.setting
    tracking.claim_store(p.tracking_uri, p.experiment, p.output_dir,
                         tracking.config_digest(snakemake.config))
    commit = tracking.git_commit(snakemake.scriptdir)
    provenance = tracking.provenance_tags(commit, tracking.config_digest(snakemake.config), SOURCE)
    report = read_json(files.report)
    train_n = [int(n) for n in report["train_n"]]
    key = tracking.run_key(p.experiment, RULE, {"setting": setting},
                           [files.model, files.report, files.table],
                           {"logged": p.logged, "code": p.code})
    sizes = {f"N{n}": part["dataset"] for n, part in report["per_n"].items()}
    scenes = sum(int(part["scenes"]) for part in sizes.values())
    name = f"safeinit-{setting}-set_net_any"
    run = tracking.TrainingRunRecord(
        run_name=f"train {setting} set_net_any", key=key, params=p.logged,
        history=report.get("history", []),
        metrics={"train_time_s": report["train_time_s"],
                 "within_scene": {f"N{n}": part["within_scene"]
                                  for n, part in report["per_n"].items()}},
        dataset_info={"scenes": scenes, "train_n": ",".join(map(str, train_n))},
        model_file=files.model, feature_names=None,
        artifacts={"metrics": [files.report], "tables": [files.table]},
        tags={**provenance, "safeinit.setting": setting, "safeinit.selector": "set_net_any",
              "safeinit.train_n": ",".join(map(str, train_n))},
        dataset=tracking.DatasetRecord(name=f"scenes {setting} N{','.join(map(str, train_n))}",
                                       source=str(Path(files.scenes[0]).parents[1]),
                                       digest=tracking.files_digest(list(files.scenes)),
                                       rows=scenes))
    info = tracking.log_training_run(
        p.tracking_uri, p.experiment, run, name,
        description=any_n_model_description(setting, p.setting_values, train_n,
                                            report.get("training_runs_n", ()),
                                            report.get("augment", ())),
        model_tags={"setting": setting, "selector": "set_net_any", "feature_map": "set",
                    "train_n": ",".join(map(str, train_n)), "data.size": scenes},
        version_tags={"setting": setting, "selector": "set_net_any", "git_commit": commit,
                      "train_n": ",".join(map(str, train_n)), "data.size": scenes})
    reused = info.pop("reused")
    write_json_atomic(snakemake.output.info, info)
    logger.info("%s run %s, %s version %s", "reused" if reused else "logged", info["run_id"],
                name, info["model_version"])


run_logged(snakemake, "track_set_net_any", main)
