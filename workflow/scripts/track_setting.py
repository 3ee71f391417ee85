"""Rule track_setting: every MLflow training run (with its registered version) and evaluation run
of one setting, each identified by its run key so that a rerun adds nothing it logged before. The
store must belong to this output folder (tracking.claim_store)."""

import functools
import sys
from pathlib import Path

sys.path.insert(0, str(Path(snakemake.scriptdir)))
from _common import run_logged  # noqa: E402

from safeinit import tracking  # noqa: E402
from safeinit.features.paper_map import feature_names  # noqa: E402
from safeinit.core.io import read_json, write_json_atomic  # noqa: E402
from safeinit.selection.selectors import (load_selector, selector_feature_names,  # noqa: E402
                                          selector_model_description)
from safeinit.core.specs import GridSpec, registered_model_name  # noqa: E402
from safeinit.datasets.run_shards import read_dataset, states_and_goals  # noqa: E402
from safeinit.reach.value_grid import load_value_grid  # noqa: E402
from safeinit.models.training import training_matrix  # noqa: E402

RULE = "track_setting"
SOURCE = "workflow/scripts/track_setting.py"


def figures_of(setting, n=None):
    """This setting's figure inputs: those of N ``n``, or (``n=None``) those of the setting."""
    folder = f"/figures/{setting}/N{n}/" if n is not None else f"/figures/{setting}/"
    return [p for p in snakemake.input.figures
            if folder in p and "/" not in p.split(folder, 1)[1]]


def files_of(files, setting, n):
    """The files of ``files`` in the folder of (setting, N)."""
    return sorted(f for f in files if f"/{setting}/N{n}/" in f)


def dataset_record(name, files, rows):
    """The MLflow dataset input of training data ``files`` (their folder and digest)."""
    return tracking.DatasetRecord(name=name, source=str(Path(files[0]).parent),
                                  digest=tracking.files_digest(files), rows=int(rows))


@functools.lru_cache(maxsize=None)
def first_runs(setting, n, rows=2):
    """The first ``rows`` training runs of (setting, N): the rows of the input examples."""
    return read_dataset(files_of(snakemake.input.shards, setting, n), n).head(rows)


def input_example(setting, n, report):
    """The model's feature rows of :func:`first_runs`."""
    return training_matrix(first_runs(setting, n), n, report["heading_encoding"],
                           report["reference"])[0]


def selector_input_example(selector, setting, n):
    """The selector's feature rows of :func:`first_runs`, as its model sees them."""
    return selector.features(*states_and_goals(first_runs(setting, n), n))


def main(logger):
    w, p = snakemake.wildcards, snakemake.params
    setting, encoding = w.setting, p.heading_encoding
    tracking.claim_store(p.tracking_uri, p.experiment, p.output_dir,
                         tracking.config_digest(snakemake.config))
    # Provenance tags, deliberately not params: a new commit or an unrelated config edit must not
    # rerun (and re-log) this job. The digest is of the whole validated config.
    commit = tracking.git_commit(snakemake.scriptdir)
    provenance = tracking.provenance_tags(commit, tracking.config_digest(snakemake.config), SOURCE)
    chosen = {}
    for n in p.n_vehicles:
        names = feature_names(n, encoding)
        for kind in p.models:
            model_file = next(m for m in snakemake.input.models if f"/N{n}/{kind}." in m)
            report_file = next(r for r in snakemake.input.reports if r.endswith(f"/N{n}/{kind}.json"))
            roc = [f for f in figures_of(setting, n) if f.endswith("/roc.png")]
            logged = p.logged[f"N{n}"][kind]
            wildcards = {"setting": setting, "n": n, "model": kind}
            key = tracking.run_key(p.experiment, RULE, wildcards,
                                   [model_file, report_file, *roc], {"logged": logged, "code": p.code})
            report = read_json(report_file)
            dataset = report["dataset"]
            shards = files_of(snakemake.input.shards, setting, n)
            name = registered_model_name(setting, n, kind)
            description = tracking.model_description(kind, setting, p.setting_values, n, names,
                                                     encoding, dataset)
            run = tracking.TrainingRunRecord(
                run_name=f"train {setting} N{n} {kind}", key=key, params=logged,
                history=report["history"],
                metrics={"val": report["validation"], "train_time_s": report["train_time_s"]},
                dataset_info=dataset, model_file=model_file, feature_names=names,
                artifacts={"figures": roc, "metrics": [report_file]},
                tags={**provenance, "safeinit.setting": setting, "safeinit.n_vehicles": n,
                      "safeinit.model_kind": kind},
                dataset=dataset_record(f"runs {setting} N{n}", shards, dataset["size"]),
                input_example=input_example(setting, n, report))
            info = tracking.log_training_run(
                p.tracking_uri, p.experiment, run, name, description=description,
                model_tags={"setting": setting, "n_vehicles": n, "model": kind,
                            "heading_encoding": encoding, "n_features": len(names),
                            "data.size": dataset["size"]},
                version_tags={"setting": setting, "n_vehicles": n, "model": kind,
                              "git_commit": commit, "data.size": dataset["size"]})
            info["validation"] = report["validation"]
            reused = info.pop("reused")  # not in the file: it says the same either way
            write_json_atomic(next(o for o in snakemake.output.training
                                   if o.endswith(f"/N{n}/{kind}.mlflow.json")), info)
            chosen.setdefault(n, {})[kind] = info
            logger.info("%s run %s, %s version %s", "reused" if reused else "logged",
                        info["run_id"], name, info["model_version"])
    cells_by_n = {}
    for path in snakemake.input.cells:
        cell = read_json(path)
        cells_by_n.setdefault(int(cell["n_vehicles"]), []).append((path, cell))
    for n in p.n_vehicles:
        output = next(o for o in snakemake.output.evaluation if o.endswith(f"/N{n}/mlflow.json"))
        model = chosen[n][p.chooser]
        cell_files = sorted(path for path, _ in cells_by_n[n])
        artifacts = {"figures": figures_of(setting, n) + figures_of(setting),
                     "tables": list(snakemake.input.tables), "cells": cell_files}
        params = {"setting": setting, "n_vehicles": n, "evaluation": p.evaluation}
        key = tracking.run_key(p.experiment, RULE, {"setting": setting, "n": n},
                               [f for files in artifacts.values() for f in files],
                               {"params": params, "model_uri": model["model_uri"], "code": p.code})
        metrics, series, rows = tracking.evaluation_summary([c for _, c in cells_by_n[n]])
        run = tracking.EvaluationRunRecord(
            run_name=f"evaluate {setting} N{n}", key=key, metrics=metrics, series=series,
            tables={"cells": rows}, params=params, artifacts=artifacts,
            tags={**provenance, "safeinit.setting": setting, "safeinit.n_vehicles": n,
                  "safeinit.training_run_id": model["run_id"]})
        info = tracking.log_evaluation_run(p.tracking_uri, p.experiment, run,
                                           model_name=model["registered_name"],
                                           model_version=model["model_version"])
        reused = info.pop("reused")
        write_json_atomic(output, info)
        logger.info("%s evaluation run %s (model %s v%s)",
                    "reused" if reused else "logged", info["run_id"],
                    model["registered_name"], model["model_version"])
    if p.selectors is not None:
        track_selectors(logger, setting, p, provenance, chosen, commit)


def track_selectors(logger, setting, p, provenance, chosen, commit):
    """A training run with its registered version per trained selector and (setting, N) (the
    models of training.models are already logged above: their runs serve as the selectors mlp /
    logistic / gbm), then one evaluation run per (setting, selector) of the selectors table, all
    with the same metric names (``tracking.SELECTOR_METRICS``)."""
    import pandas as pd

    grid = load_value_grid(snakemake.input.grid, expected=GridSpec.from_params(p.grid))
    for n in p.n_vehicles:
        for name in p.selectors["trained"]:
            model_file = next(m for m in snakemake.input.selector_models
                              if m.split("/N")[-1].startswith(f"{n}/{name}."))
            report_file = next(r for r in snakemake.input.selector_reports
                               if r.endswith(f"/N{n}/{name}.json"))
            report = read_json(report_file)
            names = selector_feature_names(report["feature_map"], n)
            logged = p.selectors_logged[f"N{n}"][name]
            key = tracking.run_key(p.experiment, RULE, {"setting": setting, "n": n,
                                                        "selector": name},
                                   [model_file, report_file], {"logged": logged, "code": p.code})
            registered = f"safeinit-{setting}-N{n}-{name}"
            dataset = report["dataset"]
            size = dataset.get("size", dataset.get("scenes"))
            scenes = "scenes" in dataset  # scene-grouped data, else the run shards
            data = dataset_record(f"{'scenes' if scenes else 'runs'} {setting} N{n}", files_of(
                snakemake.input.scenes if scenes else snakemake.input.shards, setting, n), size)
            run = tracking.TrainingRunRecord(
                run_name=f"train {setting} N{n} {name}", key=key, params=logged,
                history=report.get("history", []),
                metrics={"val": report["validation"], "train_time_s": report["train_time_s"]},
                dataset_info=dataset, model_file=model_file, feature_names=names,
                artifacts={"metrics": [report_file]},
                tags={**provenance, "safeinit.setting": setting, "safeinit.n_vehicles": n,
                      "safeinit.model_kind": name, "safeinit.selector": name},
                dataset=data,
                input_example=selector_input_example(
                    load_selector(name, model_file, report_path=report_file, grid=grid),
                    setting, n))
            info = tracking.log_training_run(
                p.tracking_uri, p.experiment, run, registered,
                description=selector_model_description(name, report["feature_map"], setting,
                                                       p.setting_values, n, len(names), dataset),
                model_tags={"setting": setting, "n_vehicles": n, "selector": name,
                            "feature_map": report["feature_map"]["map"],
                            "n_features": len(names), "data.size": size},
                version_tags={"setting": setting, "n_vehicles": n, "selector": name,
                              "git_commit": commit, "data.size": size})
            info["validation"] = report["validation"]
            reused = info.pop("reused")
            write_json_atomic(next(o for o in snakemake.output.selector_training
                                   if o.endswith(f"/N{n}/{name}.mlflow.json")), info)
            chosen.setdefault(n, {})[name] = info
            logger.info("%s selector run %s, %s version %s", "reused" if reused else "logged",
                        info["run_id"], registered, info["model_version"])
    table = pd.read_csv(snakemake.input.selector_table, dtype={"n_vehicles": str, "n_fixed": str})
    timing = pd.read_csv(snakemake.input.selector_timing)
    files = [snakemake.input.selector_table, snakemake.input.selector_timing]
    figures = list(snakemake.input.selector_figures)
    runs = {}
    for name in dict.fromkeys(table["selector"]):
        metrics, series, cells = tracking.selector_evaluation_metrics(table, timing, name)
        learned = name in p.selectors["learned"]
        models = {f"N{n}": chosen[n][name]["model_uri"] for n in p.n_vehicles} if learned else {}
        params = {"setting": setting, "selector": name, "n_vehicles": list(p.n_vehicles),
                  "kind": "learned" if learned else "reference",
                  "cells": [f"N{n}.fixed{f}" for n, f in zip(cells["n_vehicles"], cells["n_fixed"])],
                  "reference": p.selectors["reference"], "evaluation": p.evaluation,
                  "model_uri": models}
        key = tracking.run_key(p.experiment, RULE, {"setting": setting, "selector": name},
                               files + figures, {"params": params, "code": p.code})
        run = tracking.EvaluationRunRecord(
            run_name=f"select {setting} {name}", key=key, metrics=metrics, params=params,
            artifacts={"tables": files, "figures": figures}, series=series,
            tables={"cells": cells},
            tags={**provenance, "safeinit.stage": "selector_evaluation",
                  "safeinit.setting": setting, "safeinit.selector": name,
                  **({f"safeinit.model_uri.N{n}": chosen[n][name]["model_uri"]
                      for n in p.n_vehicles} if learned else {})})
        info = tracking.log_evaluation_run(p.tracking_uri, p.experiment, run)
        reused = info.pop("reused")
        runs[name] = {**info, "model_uri": models}
        logger.info("%s selector evaluation run %s (%s: gap closed %.3f)",
                    "reused" if reused else "logged", info["run_id"], name,
                    metrics.get("gap_closed", float("nan")))
    write_json_atomic(snakemake.output.selector_evaluation[0], {"setting": setting, "runs": runs})


run_logged(snakemake, "track_setting", main)
