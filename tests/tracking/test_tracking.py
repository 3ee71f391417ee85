"""MLflow tracking in a throw-away sqlite store: training runs, the registry without pickle,
idempotent writes (run keys, one version per model checksum), exclusive store creation.

The store is created once for the module (the schema migration takes several seconds) and every
test works in its own experiment or registered name of it.
"""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch

from safeinit import models, tracking
from safeinit.features.paper_map import feature_names

SRC = Path(__file__).parents[2] / "src"
EXPERIMENT = "training-test"
NAMES = feature_names(2, "raw")  # the 10 features of N = 2


class PicklePayload:
    """Unpickling this creates ``self.marker``: the code a hostile model file would run."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


class SkopsPayload:
    """skops rebuilds objects with ``__setstate__``; this one would create its marker."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __getstate__(self):
        return {"marker": self.marker}

    def __setstate__(self, state):
        Path(state["marker"]).write_text("ran")


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    root = tmp_path_factory.mktemp("mlflow")
    uri = f"sqlite:///{root}/mlflow.db"  # root is absolute: sqlite:////tmp/...
    experiment_id = tracking.init_store(uri, EXPERIMENT)
    assert tracking.init_store(uri, EXPERIMENT) == experiment_id  # idempotent
    # the store was built under a temporary name and linked: nothing half-made is left beside it
    assert sorted(p.name for p in root.iterdir() if p.name.endswith(".building")) == []
    return {"root": root, "uri": uri, "experiment_id": experiment_id}


def client_of(store):
    import mlflow

    return mlflow.MlflowClient(tracking_uri=store["uri"], registry_uri=store["uri"])


def small_data(seed=0, d=len(NAMES)):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(400, d))
    y = (X[:, 0] + X[:, 1] > 0).astype(int)
    return X[:300], y[:300], X[300:], y[300:]


def log_mlp(store, name, model_file, key, history=(), figure=None, report=None, **extra):
    run = tracking.TrainingRunRecord(
        f"train {name}", key,
        params={"setting": "v6_r4", "n_vehicles": 2, "training": {"mlp": {"hidden_units": 4}}},
        history=history, metrics={"val": {"auc": 0.75}, "train_time_s": 1.25},
        dataset_info={"size": 400, "success_rate": 0.5, "sha256": "abc123"},
        model_file=model_file, feature_names=NAMES,
        artifacts={"figures": [figure] if figure else [], "metrics": [report] if report else []},
        tags={**tracking.provenance_tags("0" * 40, "d" * 64, "workflow/scripts/track_setting.py"),
              "safeinit.setting": "v6_r4"},
        dataset=tracking.DatasetRecord("runs v6_r4 N2", str(store["root"]), "ab" * 32, 400),
        input_example=small_data()[0][:2])
    return tracking.log_training_run(store["uri"], EXPERIMENT, run, name,
                                     description="an MLP of the test",
                                     model_tags={"setting": "v6_r4"},
                                     version_tags={"setting": "v6_r4", "n_vehicles": 2,
                                                   "git_commit": "0" * 40}, **extra)


@pytest.fixture(scope="module")
def mlp_file(store):
    X, y, X_val, y_val = small_data()
    model = models.TorchMLPClassifier(hidden_units=4, epochs=3, random_state=0).fit(X, y)
    return {"model": model, "path": models.save_model(model, store["root"] / "models" / "mlp.pt"),
            "X_val": X_val}


@pytest.mark.slow  # an MLflow store
def test_a_run_on_native_kernels_says_so(store, mlp_file, monkeypatch):
    """SAFEINIT_NATIVE_KERNELS=1 (results may depend on the CPU): the run is tagged native."""
    monkeypatch.setenv("SAFEINIT_NATIVE_KERNELS", "1")
    key = tracking.run_key(EXPERIMENT, "track_setting", {"n": 2, "native": 1}, [mlp_file["path"]])
    result = log_mlp(store, "safeinit-test-N2-mlp-native", mlp_file["path"], key)
    assert client_of(store).get_run(result["run_id"]).data.tags[tracking.KERNELS_TAG] == "native"


@pytest.fixture(scope="module")
def training_run(store, mlp_file):
    figure = store["root"] / "roc.png"
    figure.write_bytes(b"\x89PNG\r\n\x1a\nnot really")
    report = store["root"] / "mlp.json"
    report.write_text(json.dumps({"validation": {"auc": 0.75}}))
    key = tracking.run_key(EXPERIMENT, "track_setting", {"n": 2}, [mlp_file["path"], report])
    result = log_mlp(store, "safeinit-test-N2-mlp", mlp_file["path"], key,
                     history=models.loss_history(mlp_file["model"]), figure=figure, report=report)
    return {"result": result, "key": key, "figure": figure, "report": report}


@pytest.mark.slow  # an MLflow store (schema migration, several seconds)
def test_training_run_is_recorded_and_registered_without_pickle(store, training_run, mlp_file):
    from mlflow.models import Model

    result = training_run["result"]
    assert result["model_version"] == 1 and result["registered_name"] == "safeinit-test-N2-mlp"
    assert result["reused"] is False
    client = client_of(store)
    run = client.get_run(result["run_id"])
    assert run.info.experiment_id == store["experiment_id"] and run.info.status == "FINISHED"
    assert run.data.params["training.mlp.hidden_units"] == "4"
    assert run.data.params["dataset.sha256"] == "abc123"
    tags = run.data.tags
    assert tags["safeinit.setting"] == "v6_r4" and tags["safeinit.git_commit"] == "0" * 40
    assert tags["mlflow.source.git.commit"] == "0" * 40
    assert tags["mlflow.source.name"] == "workflow/scripts/track_setting.py"
    assert tags["safeinit.config_sha256"] == "d" * 64
    assert tags[tracking.RUN_KEY_TAG] == training_run["key"]
    assert tags[tracking.KERNELS_TAG] == "portable"
    assert tags["safeinit.model_uri"] == "models:/safeinit-test-N2-mlp/1"
    assert {"val.auc", "dataset.size", "dataset.success_rate"} <= set(run.data.metrics)
    # training time (s, as the training job measured it) and data size also as params
    assert run.data.params["train_time_s"] == "1.250" and run.data.params["data.size"] == "400"
    # the training data as a dataset input: name, digest, source (not the data)
    [data] = run.inputs.dataset_inputs
    assert data.dataset.name == "runs v6_r4 N2" and data.dataset.digest == ("ab" * 32)[:20]
    assert json.loads(data.dataset.source)["uri"] == store["root"].resolve().as_uri()
    assert {t.key: t.value for t in data.tags}["mlflow.data.context"] == "training"
    losses = client.get_metric_history(result["run_id"], "train_loss")
    assert sorted(m.step for m in losses) == [1, 2, 3]
    artifacts = {a.path for folder in ("model_file", "figures", "metrics")
                 for a in client.list_artifacts(result["run_id"], folder)}
    assert artifacts == {"model_file/mlp.pt", "figures/roc.png", "metrics/mlp.json"}
    registered = client.get_registered_model("safeinit-test-N2-mlp")
    assert registered.description == "an MLP of the test" and registered.tags == {"setting": "v6_r4"}
    version = client.get_model_version_by_alias(result["registered_name"], tracking.DEFAULT_ALIAS)
    assert int(version.version) == 1 and version.run_id == result["run_id"]
    assert version.tags[tracking.MODEL_SHA_TAG] == tracking.file_sha256(mlp_file["path"])
    assert (version.tags["setting"], version.tags["n_vehicles"], version.tags["git_commit"]) == \
        ("v6_r4", "2", "0" * 40)
    # the logged model: a pyfunc over the weights file, feature names in the signature, no pickle
    import mlflow

    local = Path(mlflow.artifacts.download_artifacts(artifact_uri=result["model_uri"]))
    mlmodel = Model.load(str(local / "MLmodel"))
    assert set(mlmodel.flavors) == {"python_function"}
    assert mlmodel.flavors["python_function"]["loader_module"] == "safeinit.tracking"
    assert mlmodel.signature.inputs.input_names() == NAMES
    assert not [p for p in local.rglob("*") if p.suffix in (".pkl", ".pth", ".pickle")]
    # what a clean environment needs: pinned requirements (the loader's imports included) and
    # the safeinit package as the model's code path; an input example of two feature rows
    required = {line.split("==")[0] for line in (local / "requirements.txt").read_text().split()}
    assert {"mlflow", "torch", "numba", "numpy", "pandas", "pyarrow", "scipy", "scikit-learn",
            "skops"} <= required
    assert (local / "code" / "safeinit" / "tracking.py").is_file()
    assert not list((local / "code").rglob("__pycache__"))
    example = json.loads((local / "input_example.json").read_text())
    assert example["columns"] == NAMES and len(example["data"]) == 2
    assert mlflow.get_logged_model(mlmodel.model_id).name == "safeinit-test-N2-mlp"

    loaded = tracking.load_registered_model(store["uri"], result["registered_name"])
    assert loaded.kind == "mlp" and loaded.run_id == result["run_id"] and loaded.version == 1
    X_val = mlp_file["X_val"]
    np.testing.assert_array_equal(loaded.predict_proba(X_val),
                                  models.load_model(mlp_file["path"]).predict_proba(X_val))
    pyfunc = mlflow.pyfunc.load_model(result["model_uri"])  # via safeinit.tracking._load_pyfunc
    import pandas as pd

    # the pyfunc path goes through MLflow's input conversion of the DataFrame; its predictions
    # were measured to differ from the direct ones by at most one float32 ulp (6e-8), never more
    np.testing.assert_allclose(pyfunc.predict(pd.DataFrame(X_val, columns=NAMES)),
                               loaded.predict_proba(X_val)[:, 1], rtol=0, atol=2.5e-7)


@pytest.mark.slow  # an MLflow store (schema migration, several seconds)
def test_a_rerun_with_the_same_key_reuses_the_run_and_the_version(store, training_run, mlp_file):
    again = log_mlp(store, "safeinit-test-N2-mlp", mlp_file["path"], training_run["key"])
    assert again["reused"] is True
    assert (again["run_id"], again["model_version"]) == (training_run["result"]["run_id"], 1)
    client = client_of(store)
    runs = client.search_runs([store["experiment_id"]],
                              f"tags.`{tracking.RUN_KEY_TAG}` = '{training_run['key']}'")
    assert len(runs) == 1
    assert len(client.search_model_versions("name = 'safeinit-test-N2-mlp'")) == 1


@pytest.mark.slow  # an MLflow store (schema migration, several seconds)
def test_a_new_key_with_the_same_model_file_registers_no_second_version(store, mlp_file):
    name = "safeinit-test-samefile"
    first = log_mlp(store, name, mlp_file["path"], "key-a")
    second = log_mlp(store, name, mlp_file["path"], "key-b")  # e.g. a retrain, identical bytes
    assert first["run_id"] != second["run_id"]
    assert first["model_version"] == second["model_version"] == 1
    assert len(client_of(store).search_model_versions(f"name = '{name}'")) == 1


@pytest.mark.slow  # an MLflow store (schema migration, several seconds)
def test_a_leftover_running_run_of_the_key_becomes_killed(store, mlp_file):
    client = client_of(store)
    key = "key-killed-job"
    # what a job killed half-way leaves: a RUNNING run carrying its key
    leftover = client.create_run(store["experiment_id"], tags={tracking.RUN_KEY_TAG: key},
                                 run_name="train killed")
    result = log_mlp(store, "safeinit-test-killed", mlp_file["path"], key)
    assert client.get_run(leftover.info.run_id).info.status == "KILLED"
    runs = client.search_runs([store["experiment_id"]], f"tags.`{tracking.RUN_KEY_TAG}` = '{key}'")
    assert sorted(r.info.status for r in runs) == ["FINISHED", "KILLED"]
    assert [r.info.run_id for r in runs if r.info.status == "FINISHED"] == [result["run_id"]]


def evaluation_cells():
    """Two evaluation cells of one (setting, N): N_fixed 1 and 0, 20 runs each."""
    def cell(n_fixed, learned, random, oracle):
        return {"setting": "v6_r4", "n_vehicles": 2, "n_fixed": n_fixed, "n_runs": 20,
                "confidence": 0.95, "learned_n_success": learned, "learned_p_s": 5.0 * learned,
                "random_n_success": random, "random_p_s": 5.0 * random,
                "expected_random_n_success": random, "oracle_n_success": oracle,
                "learned_violations_per_run": 0.1 * n_fixed, "gap_closed": 0.3 + 0.4 * n_fixed,
                "mcnemar_b": 2 + n_fixed, "mcnemar_c": 1}
    return [cell(1, 10, 8, 14), cell(0, 12, 11, 20)]


def test_evaluation_metrics_are_pooled_over_the_cells():
    metrics, series, rows = tracking.evaluation_summary(evaluation_cells())
    assert metrics["n_runs"] == 40 and metrics["n_cells"] == 2
    assert metrics["learned_p_s"] == pytest.approx(100 * 22 / 40)  # summed successes / runs
    assert metrics["oracle_p_s"] == pytest.approx(100 * 34 / 40)
    # the gap closed: the mean over the cells, as the selectors table pools it
    assert metrics["gap_closed"] == pytest.approx(0.5)
    assert metrics["diff_p_s"] == pytest.approx(100 * (22 - 19) / 40)
    assert metrics["learned_violations_per_run"] == pytest.approx(0.05)  # run-weighted mean
    assert metrics["mcnemar_b"] == 5 and "confidence" not in metrics
    assert "random_violations_per_run" not in metrics  # not in the cells: not invented
    assert series["by_N_fixed.learned_p_s"] == {0: 60.0, 1: 50.0}
    assert [r["n_fixed"] for r in rows] == [0, 1]
    # a full experiment's N has up to N cells of ~60 entries: still <= 40 metrics
    many = [dict(evaluation_cells()[0], n_fixed=f, **{f"x{i}": 1.0 for i in range(60)})
            for f in range(8)]
    metrics, series, _ = tracking.evaluation_summary(many)
    assert len(metrics) + len(series) <= 40
    with pytest.raises(ValueError, match="no evaluation cells"):
        tracking.evaluation_summary([])


@pytest.mark.slow  # an MLflow store (schema migration, several seconds)
def test_evaluation_run_links_the_model_and_is_idempotent(store, training_run, tmp_path):
    table = tmp_path / "table.csv"
    table.write_text("N,p_s\n4,50.0\n")
    cells = evaluation_cells()
    metrics, series, rows = tracking.evaluation_summary(cells)
    key = tracking.run_key(EXPERIMENT, "track_setting", {"n": 2}, [table])

    def log():
        run = tracking.EvaluationRunRecord("evaluate N2", key, metrics=metrics, series=series,
                                           params={"setting": "v6_r4", "n_vehicles": 2},
                                           artifacts={"tables": [table]}, tables={"cells": rows})
        return tracking.log_evaluation_run(store["uri"], EXPERIMENT, run,
                                           model_name="safeinit-test-N2-mlp", model_version=1)

    result = log()
    run = client_of(store).get_run(result["run_id"])
    assert run.data.metrics["learned_p_s"] == pytest.approx(100 * 22 / 40)
    assert run.data.metrics["n_cells"] == 2 and len(run.data.metrics) <= 40
    history = client_of(store).get_metric_history(result["run_id"], "by_N_fixed.learned_p_s")
    assert sorted((m.step, m.value) for m in history) == [(0, 60.0), (1, 50.0)]  # step = N_fixed
    assert [a.path for a in client_of(store).list_artifacts(result["run_id"], "tables")] == \
        ["tables/cells.json", "tables/table.csv"]
    assert run.data.params["model_uri"] == "models:/safeinit-test-N2-mlp/1"
    assert run.data.params["setting"] == "v6_r4" and run.data.params["n_vehicles"] == "2"
    assert run.data.tags["safeinit.model_version"] == "1"
    assert run.data.tags[tracking.KERNELS_TAG] == "portable"  # SAFEINIT_NATIVE_KERNELS unset
    again = log()
    assert again["reused"] is True and again["run_id"] == result["run_id"]


# --------------------------------------------------------------------------------------------
# No code path runs a planted payload (registry, .pt, .skops)
# --------------------------------------------------------------------------------------------

@pytest.mark.slow  # an MLflow store (schema migration, several seconds)
def test_a_pickled_registry_model_is_refused_and_its_payload_never_runs(store, tmp_path):
    """What an older safeinit registered (mlflow's pytorch flavour, pickle): refused by name."""
    import mlflow

    marker = tmp_path / "payload-ran"
    name = "safeinit-test-pickled"
    mlflow.set_tracking_uri(store["uri"])
    mlflow.set_registry_uri(store["uri"])
    with mlflow.start_run(experiment_id=store["experiment_id"]):
        info = mlflow.pytorch.log_model(torch.nn.Linear(2, 1), name="model",
                                        serialization_format="pickle",
                                        registered_model_name=name, pip_requirements=["torch"])
    stored = Path(mlflow.get_logged_model(info.model_id).artifact_location.removeprefix("file://"))
    pickled = [p for p in stored.rglob("model.pth")]
    assert len(pickled) == 1, sorted(stored.rglob("*"))
    torch.save(PicklePayload(marker), pickled[0])  # the planted payload
    with pytest.raises(tracking.UnsafeModelError, match=rf"{name}' version 1 .*refused"):
        tracking.load_registered_model(store["uri"], name, version=1)
    assert not marker.exists()
    # the payload is real: mlflow's own pickle loader runs it (in a child process)
    proof = subprocess.run([sys.executable, "-c", textwrap.dedent(f"""
        import mlflow, sys
        mlflow.set_registry_uri({store['uri']!r}); mlflow.set_tracking_uri({store['uri']!r})
        try:
            mlflow.pytorch.load_model("models:/{name}/1")
        except Exception:
            pass
    """)], capture_output=True, text=True, timeout=120, env=dict(os.environ, PYTHONPATH=str(SRC)))
    assert marker.exists(), proof.stderr[-2000:]


@pytest.mark.slow  # an MLflow store (schema migration, several seconds)
def test_a_payload_planted_in_a_registered_weights_file_never_runs(store, tmp_path):
    import mlflow

    X, y, X_val, y_val = small_data(3)
    model = models.TorchMLPClassifier(hidden_units=3, epochs=1, random_state=3).fit(X, y)
    path = models.save_model(model, tmp_path / "mlp.pt")
    name = "safeinit-test-planted"
    result = log_mlp(store, name, path, "key-planted")
    stored = Path(mlflow.get_logged_model(_model_id(store, name))
                  .artifact_location.removeprefix("file://"))
    weights = list(stored.rglob("mlp.pt"))
    assert len(weights) == 1
    marker = tmp_path / "payload-ran"
    torch.save(PicklePayload(marker), weights[0])
    with pytest.raises(tracking.UnsafeModelError, match="differs from the one registered"):
        tracking.load_registered_model(store["uri"], name)
    with pytest.raises(models.ModelFileError, match="cannot be read as a safe torch file"):
        mlflow.pyfunc.load_model(f"models:/{name}/{result['model_version']}")
    assert not marker.exists()


def _model_id(store, name):
    version = client_of(store).get_model_version(name, "1")
    return version.source.removeprefix("models:/")


@pytest.mark.slow  # an MLflow store (schema migration, several seconds)
def test_the_store_read_directly_gives_what_mlflow_gives(store, training_run, mlp_file, tmp_path):
    """registered_files (the online call's sqlite read, no MLflow import): the same version,
    run, verified weights, tags and report folder as MLflow; a tampered file refused alike."""
    import mlflow

    result = training_run["result"]
    name = result["registered_name"]
    files = tracking.registered_files(store["uri"], name)
    assert files.version == 1 and files.run_id == result["run_id"]
    assert files.model_tags == {"setting": "v6_r4"}
    assert files.run_params["training.mlp.hidden_units"] == "4"
    assert tracking.file_sha256(files.weights) == tracking.file_sha256(mlp_file["path"])
    assert (files.run_artifacts / "metrics" / "mlp.json").read_text() == \
        training_run["report"].read_text()
    assert tracking.registered_files(store["uri"], name, version=1) == files
    with pytest.raises(LookupError, match=rf"alias 'nope' not found in .*registered: .*{name}"):
        tracking.registered_files(store["uri"], name, alias="nope")
    with pytest.raises(LookupError, match="version 7 not found"):
        tracking.registered_files(store["uri"], name, version=7)
    with pytest.raises(tracking.NotReadableDirectly):
        tracking.registered_files(f"sqlite:///{tmp_path}/none.db", name)
    # a weights file changed after registration: refused, its payload never read
    path = models.save_model(mlp_file["model"], tmp_path / "mlp.pt")
    planted = "safeinit-test-direct-planted"
    log_mlp(store, planted, path, "key-direct-planted")
    stored = Path(mlflow.get_logged_model(_model_id(store, planted))
                  .artifact_location.removeprefix("file://"))
    next(stored.rglob("mlp.pt")).write_bytes(b"not the registered weights")
    with pytest.raises(tracking.UnsafeModelError, match="differs from the one registered"):
        tracking.registered_files(store["uri"], planted)


def test_payloads_in_pt_and_skops_files_never_run(tmp_path):
    import skops.io

    pt_marker, skops_marker = tmp_path / "pt-ran", tmp_path / "skops-ran"
    torch.save({"format": models.MLP_FILE_FORMAT, "config": PicklePayload(pt_marker)},
               tmp_path / "mlp.pt")
    skops.io.dump({"format": models.SKLEARN_FILE_FORMAT, "estimator": SkopsPayload(skops_marker)},
                  tmp_path / "gbm.skops")
    with pytest.raises(models.ModelFileError):
        models.load_model(tmp_path / "mlp.pt")
    with pytest.raises(models.ModelFileError, match="checksum"):
        models.load_model(tmp_path / "gbm.skops")  # no checksum: refused before skops reads it
    # the checksum is no signature: with a valid one forged, skops' type allow-list refuses it
    forged = tmp_path / "forged.skops"
    forged.write_bytes(models.base._with_skops_checksum((tmp_path / "gbm.skops").read_bytes()))
    with pytest.raises(models.ModelFileError, match="allow-list"):
        models.load_model(forged)
    assert not pt_marker.exists() and not skops_marker.exists()
    # both payloads are real: the unsafe loaders run them
    torch.load(tmp_path / "mlp.pt", weights_only=False)
    skops.io.load(tmp_path / "gbm.skops", trusted=skops.io.get_untrusted_types(
        file=tmp_path / "gbm.skops"))
    assert pt_marker.exists() and skops_marker.exists()


# --------------------------------------------------------------------------------------------
# The store: no Default experiment, exclusive creation
# --------------------------------------------------------------------------------------------

@pytest.mark.slow  # an MLflow store (schema migration, several seconds)
def test_the_store_has_no_default_experiment(store):
    names = {e.name for e in client_of(store).search_experiments()}
    assert "Default" not in names and EXPERIMENT in names


@pytest.mark.slow  # an MLflow store (schema migration, several seconds)
def test_a_second_creator_never_replaces_a_store_already_logged_to(tmp_path, monkeypatch):
    """The race of two creators: B decided there was no store before A's appeared. B must use
    A's store (os.link fails) instead of renaming its own over it (a logged run was lost)."""
    uri = f"sqlite:///{tmp_path}/mlflow.db"
    experiment_id = tracking.init_store(uri, "race")
    client = tracking._client(uri)
    logged = client.create_run(experiment_id, run_name="logged by A").info.run_id
    monkeypatch.setattr(tracking, "_store_exists", lambda database: False)
    assert tracking.init_store(uri, "race") == experiment_id
    monkeypatch.undo()
    assert tracking._client(uri).get_run(logged).info.run_name == "logged by A"
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".building")]


def test_provenance_helpers(tmp_path):
    assert tracking.git_commit(tmp_path) == "unknown"
    commit = tracking.git_commit(Path(__file__).parent)
    assert commit == "unknown" or len(commit) == 40
    assert tracking.config_digest({"a": 1, "b": [2]}) == tracking.config_digest({"b": [2], "a": 1})
    assert tracking.config_digest({"a": 1}) != tracking.config_digest({"a": 2})
    f = tmp_path / "x"
    f.write_text("1")
    first = tracking.run_key("e", "r", {"n": 3}, [f])
    assert first == tracking.run_key("e", "r", {"n": "3"}, [f])
    f.write_text("2")
    assert tracking.run_key("e", "r", {"n": 3}, [f]) != first


JOB_SCRIPT = textwrap.dedent("""
    import json, sys
    import numpy as np
    from safeinit import models, tracking
    uri, experiment, seed, out = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(200, 6)); y = (X[:, 0] > 0).astype(int)
    model = models.logistic_baseline(random_state=seed).fit(X, y)
    history = models.loss_history(model, X, y)
    path = models.save_model(model, f"{out}.skops", history=history)
    run = tracking.TrainingRunRecord(f"job-{seed}", f"key-{seed}", {"seed": seed}, history, {},
                                     {"n_rows": 200}, path, [f"x{i}" for i in range(6)])
    result = tracking.log_training_run(uri, experiment, run, "safeinit-test-concurrent")
    json.dump(result, open(f"{out}.json", "w"))
""")


@pytest.mark.slow
def test_two_training_jobs_at_once_both_land(store, tmp_path):
    experiment = "concurrency-test"
    experiment_id = tracking.init_store(store["uri"], experiment)
    script = tmp_path / "job.py"
    script.write_text(JOB_SCRIPT)
    env = dict(os.environ, PYTHONPATH=str(SRC))
    jobs = [subprocess.Popen([sys.executable, str(script), store["uri"], experiment, str(seed),
                              str(tmp_path / f"job{seed}")], env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            for seed in (1, 2)]
    outputs = [job.communicate(timeout=300)[0] for job in jobs]
    for job, output in zip(jobs, outputs):
        assert job.returncode == 0, output
    results = [json.loads((tmp_path / f"job{seed}.json").read_text()) for seed in (1, 2)]
    assert sorted(r["model_version"] for r in results) == [1, 2]
    client = client_of(store)
    runs = client.search_runs([experiment_id])
    assert {r.info.run_id for r in runs} == {r["run_id"] for r in results}
    versions = client.search_model_versions("name = 'safeinit-test-concurrent'")
    assert {v.run_id for v in versions} == {r["run_id"] for r in results}
    for result, seed in zip(results, (1, 2)):  # the skops file loads back and agrees
        registered = tracking.load_registered_model(store["uri"], "safeinit-test-concurrent",
                                                    version=result["model_version"])
        X = np.random.default_rng(seed).normal(size=(20, 6))
        saved = models.load_model(tmp_path / f"job{seed}.skops")
        np.testing.assert_array_equal(registered.predict_proba(X), saved.predict_proba(X))


# --------------------------------------------------------------------------------------------
# Selectors: one evaluation run per (setting, selector), the same metric names for every one
# --------------------------------------------------------------------------------------------

def _selector_tables():
    import pandas as pd

    rows = []
    for name, base in (("paper_mlp", 50.0), ("interaction_gbm", 70.0), ("rollout", 100.0)):
        for n, f in ((3, 0), (3, 1), (4, 0)):
            rows.append({"setting": "v6_r4", "selector": name, "n_vehicles": str(n),
                         "n_fixed": str(f), "n_runs": 20, "n_success": int((base + 5 * f) / 5),
                         "p_s": (base + 5 * f) * 20 / 100 * 5, "p_s_low": base - 5,
                         "p_s_high": base + 5,
                         "violations_per_run": 0.1, "gap_closed": base / 100 + 0.01 * n,
                         "expected_random_p_s": 40.0, "oracle_p_s": 100.0, "mcnemar_b": 2,
                         "mcnemar_c": 1, "mcnemar_p": 0.5})
        rows.append({**rows[-1], "n_vehicles": "all", "n_fixed": "all", "gap_closed": base / 100})
    timing = pd.DataFrame([{"selector": r["selector"], "n_vehicles": int(r["n_vehicles"]),
                            "n_fixed": int(r["n_fixed"]), "online_time_s": 0.002 * (1 + i % 4)}
                           for i, r in enumerate(rows) if r["n_vehicles"] != "all"])
    return pd.DataFrame(rows), timing


def test_selector_metrics_have_the_same_names_for_every_selector():
    table, timing = _selector_tables()
    seen = []
    for name in ("paper_mlp", "interaction_gbm", "rollout"):
        metrics, series, cells = tracking.selector_evaluation_metrics(table, timing, name)
        # pooled metrics only; the cells are a table, the N dependence a step series
        assert set(metrics) == set(tracking.SELECTOR_METRICS)
        assert set(series) == {f"by_N.{k}" for k in tracking.SELECTOR_SERIES}
        assert all(sorted(v) == [3, 4] for v in series.values())  # step = N
        assert [(n, f) for n, f in zip(cells["n_vehicles"], cells["n_fixed"])] == \
            [(3, 0), (3, 1), (4, 0)]
        seen.append(sorted(metrics))
    assert seen[0] == seen[1] == seen[2]
    metrics, series, cells = tracking.selector_evaluation_metrics(table, timing, "interaction_gbm")
    assert metrics["gap_closed"] == 0.7
    # N = 3 pools its two cells: (14 + 15) successes of 40 runs; gap closed: their mean
    assert series["by_N.p_s"] == {3: pytest.approx(100 * 29 / 40), 4: pytest.approx(70.0)}
    assert series["by_N.gap_closed"] == {3: pytest.approx(0.73), 4: pytest.approx(0.74)}
    own = timing[timing["selector"] == "interaction_gbm"]["online_time_s"]
    assert metrics["online_time_ms"] == pytest.approx(1000 * own.mean())
    assert list(cells["online_time_ms"]) == pytest.approx(list(1000 * own))
    with pytest.raises(ValueError, match="no rows"):
        tracking.selector_evaluation_metrics(table, timing, "hybrid_2")


@pytest.mark.slow  # an MLflow store (schema migration, several seconds)
def test_selector_evaluation_runs_chart_the_cells_and_are_idempotent(store, tmp_path):
    table, timing = _selector_tables()
    path = tmp_path / "v6_r4_selectors.csv"
    table.to_csv(path, index=False)
    ids = {}
    for name in ("paper_mlp", "interaction_gbm"):
        metrics, series, cells = tracking.selector_evaluation_metrics(table, timing, name)
        key = tracking.run_key(EXPERIMENT, "track_setting", {"selector": name}, [path])

        def log():
            run = tracking.EvaluationRunRecord(
                f"select v6_r4 {name}", key, metrics=metrics,
                params={"selector": name}, artifacts={"tables": [path]},
                series=series, tags={"safeinit.stage": "selector_evaluation"},
                tables={"cells": cells})
            return tracking.log_evaluation_run(store["uri"], EXPERIMENT, run)

        first = log()
        assert log() == {**first, "reused": True}
        ids[name] = first["run_id"]
    client = client_of(store)
    runs = {n: client.get_run(i) for n, i in ids.items()}
    assert set(runs["paper_mlp"].data.metrics) == set(runs["interaction_gbm"].data.metrics)
    assert runs["interaction_gbm"].data.tags["safeinit.stage"] == "selector_evaluation"
    assert len(runs["paper_mlp"].data.metrics) <= 40
    history = client.get_metric_history(ids["interaction_gbm"], "by_N.gap_closed")
    assert [(m.step, m.value) for m in sorted(history, key=lambda m: m.step)] == \
        [(3, pytest.approx(0.73)), (4, pytest.approx(0.74))]
    # the per-cell detail is a logged table (mlflow.log_table), one row per cell
    local = client.download_artifacts(ids["interaction_gbm"], "tables/cells.json", str(tmp_path))
    table_json = json.loads(Path(local).read_text())
    assert len(table_json["data"]) == 3 and "gap_closed" in table_json["columns"]


# --------------------------------------------------------------------------------------------
# The store after a crash, and one store per output folder
# --------------------------------------------------------------------------------------------

HOT_WRITER = textwrap.dedent("""
    import sqlite3, sys, time
    db = sqlite3.connect(sys.argv[1], isolation_level=None)
    db.execute("PRAGMA cache_size = 5")  # a small cache: the transaction spills into the file
    db.execute("BEGIN IMMEDIATE")
    db.execute("CREATE TABLE half_written (k INTEGER, v TEXT)")
    for k in range(20000):
        db.execute("INSERT INTO half_written VALUES (?, ?)", (k, "x" * 200))
    print("ready", flush=True)
    time.sleep(120)
""")


def leave_hot_journal(database):
    """SIGKILL a writer in the middle of a transaction on ``database``: its journal stays."""
    import signal

    writer = subprocess.Popen([sys.executable, "-c", HOT_WRITER, str(database)],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert writer.stdout.readline().strip() == "ready"
    finally:
        writer.send_signal(signal.SIGKILL)
        writer.wait(timeout=30)
    journal = database.with_name(database.name + "-journal")
    assert journal.is_file() and journal.stat().st_size > 0
    return journal


def run_names(database):
    import sqlite3

    with sqlite3.connect(str(database)) as db:
        return sorted(name for (name,) in db.execute("SELECT name FROM runs"))


@pytest.mark.slow  # an MLflow store
def test_a_hot_journal_is_rolled_back_and_the_store_keeps_its_history(store, training_run,
                                                                       tmp_path):
    import shutil
    import sqlite3

    from safeinit.core.io import DataFileError

    database = tmp_path / "mlflow" / "mlflow.db"
    database.parent.mkdir()
    shutil.copy(Path(store["root"]) / "mlflow.db", database)  # a store with history
    before = run_names(database)
    assert before
    journal = leave_hot_journal(database)
    hot = journal.read_bytes()
    # what a read-only check saw before: SQLite cannot roll back without writing
    with pytest.raises(sqlite3.OperationalError, match="readonly"):
        with sqlite3.connect(f"{database.resolve().as_uri()}?mode=ro", uri=True) as db:
            db.execute("PRAGMA quick_check").fetchone()
    tracking.check_sqlite_store(database)  # not damage: rolled back under the store's lock
    assert not journal.exists()
    assert run_names(database) == before  # every committed run kept
    with sqlite3.connect(str(database)) as db:
        tables = {name for (name,) in db.execute("SELECT name FROM sqlite_master")}
    assert "half_written" not in tables  # the killed transaction is gone
    # the resumed writer logs into it
    uri = f"sqlite:///{database}"
    run = tracking.EvaluationRunRecord("evaluate after the kill", "key-after-kill", {"p_s": 1.0})
    assert tracking.log_evaluation_run(uri, EXPERIMENT, run)["reused"] is False
    assert run_names(database) == sorted(before + ["evaluate after the kill"])
    # a damaged store is still reported, and the remedy names the journal with the database
    database.write_bytes(database.read_bytes()[:5000])
    with pytest.raises(DataFileError, match="damaged SQLite database") as caught:
        tracking.check_sqlite_store(database)
    assert "mlflow.db-journal" in str(caught.value) and "store.json" in str(caught.value)
    assert [p.name for p in tracking.store_files(database)] == [
        "mlflow.db", "mlflow.db-journal", "mlflow.db-wal", "mlflow.db-shm", "mlflow.db.lock",
        "store.json"]
    # a journal left beside a deleted store would be replayed into the new one: init_store
    # deletes it first, and the new store is sound (another folder: mlflow caches the
    # connections of a URI for the life of the process)
    fresh = tmp_path / "fresh" / "mlflow.db"
    fresh.parent.mkdir()
    orphan = fresh.with_name("mlflow.db-journal")
    orphan.write_bytes(hot)
    tracking.init_store(f"sqlite:///{fresh}", "after-the-remedy")
    assert not orphan.exists()
    tracking.check_sqlite_store(fresh)


@pytest.mark.slow  # an MLflow store
def test_a_store_belongs_to_one_output_folder(store, tmp_path):
    first, second = tmp_path / "results", tmp_path / "other"
    tracking.init_store(store["uri"], "owned", output_dir=first, config_digest="c" * 64)
    tracking.claim_store(store["uri"], "owned", first)  # its own folder: accepted again
    tags = client_of(store).get_experiment_by_name("owned").tags
    assert tags[tracking.OWNER_TAG] == os.path.relpath(first, store["root"])
    assert tags[tracking.OWNER_CONFIG_TAG] == "c" * 64
    with pytest.raises(tracking.TrackingStoreError) as refused:
        tracking.claim_store(store["uri"], "owned", second)
    message = str(refused.value)
    assert f"belongs to the output folder {first}" in message and str(second) in message
    assert f"tracking_uri: sqlite:///{second}/mlflow/mlflow.db" in message  # how to fix it
    with pytest.raises(tracking.TrackingStoreError, match="belongs to the output folder"):
        tracking.init_store(store["uri"], "owned", output_dir=second)
