"""MLflow tracking in a throw-away sqlite store: training run, registry, concurrency, the UI.

The store is created once for the module (the schema migration takes several seconds) and every
test works in its own experiment of it.
"""

import json
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from safeinit import models, tracking

SRC = Path(__file__).parents[1] / "src"
EXPERIMENT = "training-test"


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    root = tmp_path_factory.mktemp("mlflow")
    uri = f"sqlite:///{root}/mlflow.db"  # root is absolute: sqlite:////tmp/...
    experiment_id = tracking.init_store(uri, EXPERIMENT)
    assert tracking.init_store(uri, EXPERIMENT) == experiment_id  # idempotent
    # the store was built under a temporary name and renamed: nothing half-made is left beside it
    assert sorted(p.name for p in root.iterdir() if p.name.endswith(".building")) == []
    return {"root": root, "uri": uri, "experiment_id": experiment_id}


def small_data(seed=0):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(400, 8))
    y = (X[:, 0] + X[:, 1] > 0).astype(int)
    return X[:300], y[:300], X[300:], y[300:]


@pytest.fixture(scope="module")
def training_run(store):
    X, y, X_val, y_val = small_data()
    model = models.MLPClassifier(hidden_units=4, epochs=3, random_state=0).fit(X, y, X_val, y_val)
    model_file = models.save_model(model, store["root"] / "models" / "mlp.pt")
    result = tracking.log_training_run(
        store["uri"], EXPERIMENT, "train-N4-mlp",
        params={"setting": "v6_r4", "n_vehicles": 4, "training": {"mlp": model.params()}},
        history=model.history_,
        metrics={"val": models.classification_metrics(y_val, model.predict_proba(X_val))},
        dataset_info={"n_rows": 400, "success_rate": float(np.mean(y)), "sha256": "abc123"},
        model=model, model_file=model_file, registered_name="safeinit-test-N4-mlp",
        tags={"safeinit.setting": "v6_r4"})
    return {"result": result, "model_file": model_file, "X_val": X_val}


def test_training_run_is_recorded_and_registered(store, training_run):
    import mlflow

    result = training_run["result"]
    assert result["model_version"] == 1 and result["registered_name"] == "safeinit-test-N4-mlp"
    client = mlflow.MlflowClient(tracking_uri=store["uri"], registry_uri=store["uri"])
    run = client.get_run(result["run_id"])
    assert run.info.experiment_id == store["experiment_id"]
    assert run.data.params["training.mlp.hidden_units"] == "4"
    assert run.data.params["dataset.sha256"] == "abc123"
    assert run.data.tags["safeinit.setting"] == "v6_r4"
    assert {"val.auc", "val.accuracy", "val.brier", "dataset.n_rows",
            "dataset.success_rate"} <= set(run.data.metrics)
    losses = client.get_metric_history(result["run_id"], "train_loss")
    assert sorted(m.step for m in losses) == [1, 2, 3]
    artifacts = [a.path for a in client.list_artifacts(result["run_id"], "model_file")]
    assert artifacts == ["model_file/mlp.pt"]
    aliased = client.get_model_version_by_alias(result["registered_name"], tracking.DEFAULT_ALIAS)
    assert int(aliased.version) == 1

    registered = tracking.load_registered_model(store["uri"], result["registered_name"])
    assert registered.flavor == "pytorch" and registered.run_id == result["run_id"]
    X_val = training_run["X_val"]
    np.testing.assert_array_equal(registered.predict_proba(X_val),
                                  models.load_model(training_run["model_file"]).predict_proba(X_val))


def test_evaluation_run_links_the_model(store, training_run, tmp_path):
    import mlflow

    table = tmp_path / "table.csv"
    table.write_text("N,p_s\n4,50.0\n")
    result = tracking.log_evaluation_run(
        store["uri"], EXPERIMENT, "evaluate-N4",
        metrics={"N4": {"fixed0": {"learned": {"p_s": 50.0}, "random": {"p_s": float("nan")}}}},
        artifacts=[table], model_name="safeinit-test-N4-mlp", model_version=1)
    run = mlflow.MlflowClient(tracking_uri=store["uri"]).get_run(result["run_id"])
    assert run.data.metrics["N4.fixed0.learned.p_s"] == 50.0
    assert np.isnan(run.data.metrics["N4.fixed0.random.p_s"])
    assert run.data.params["model_uri"] == "models:/safeinit-test-N4-mlp/1"
    assert run.data.tags["safeinit.model_version"] == "1"


JOB_SCRIPT = textwrap.dedent("""
    import json, sys
    import numpy as np
    from safeinit import models, tracking
    uri, experiment, seed, out = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(200, 6)); y = (X[:, 0] > 0).astype(int)
    model = models.LogisticBaseline(random_state=seed).fit(X, y)
    path = models.save_model(model, f"{out}.skops")
    result = tracking.log_training_run(uri, experiment, f"job-{seed}", {"seed": seed},
                                       model.history_, {}, {"n_rows": 200}, model, path,
                                       "safeinit-test-concurrent")
    json.dump(result, open(f"{out}.json", "w"))
""")


@pytest.mark.slow  # several processes at once
def test_two_training_jobs_at_once_both_land(store, tmp_path):
    import mlflow

    experiment = "concurrency-test"
    experiment_id = tracking.init_store(store["uri"], experiment)
    script = tmp_path / "job.py"
    script.write_text(JOB_SCRIPT)
    env = dict(os.environ, PYTHONPATH=str(SRC))
    jobs = [subprocess.Popen([sys.executable, str(script), store["uri"], experiment, str(seed),
                              str(tmp_path / f"job{seed}")], env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            for seed in (1, 2)]
    outputs = [job.communicate(timeout=180)[0] for job in jobs]
    for job, output in zip(jobs, outputs):
        assert job.returncode == 0, output
    results = [json.loads((tmp_path / f"job{seed}.json").read_text()) for seed in (1, 2)]
    assert sorted(r["model_version"] for r in results) == [1, 2]
    client = mlflow.MlflowClient(tracking_uri=store["uri"], registry_uri=store["uri"])
    runs = client.search_runs([experiment_id])
    assert {r.info.run_id for r in runs} == {r["run_id"] for r in results}
    versions = client.search_model_versions("name = 'safeinit-test-concurrent'")
    assert {v.run_id for v in versions} == {r["run_id"] for r in results}
    # the sklearn flavour loads back and agrees with the saved file
    for result, seed in zip(results, (1, 2)):
        registered = tracking.load_registered_model(store["uri"], "safeinit-test-concurrent",
                                                    version=result["model_version"])
        X = np.random.default_rng(seed).normal(size=(20, 6))
        saved = models.load_model(tmp_path / f"job{seed}.skops")
        np.testing.assert_array_equal(registered.predict_proba(X), saved.predict_proba(X))


def free_loopback_port():
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def http(url, body=None, timeout=5):
    data = None if body is None else json.dumps(body).encode()
    request = urllib.request.Request(url, data=data, headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(request, timeout=timeout) as response:
        return response.read().decode()


@pytest.mark.slow  # starts the MLflow UI server
def test_ui_serves_the_training_run(store, training_run):
    port = free_loopback_port()
    mlflow_cli = Path(sys.executable).parent / "mlflow"
    env = dict(os.environ, MLFLOW_SERVER_ENABLE_JOB_EXECUTION="false",
               MLFLOW_DISABLE_TELEMETRY="true")
    server = subprocess.Popen(
        [str(mlflow_cli), "ui", "--backend-store-uri", store["uri"], "--host", "127.0.0.1",
         "--port", str(port), "--workers", "1"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while True:
            assert server.poll() is None, server.stderr.read().decode()[-2000:]
            try:
                if http(f"{base}/health", timeout=2).strip() == "OK":
                    break
            except OSError:
                pass
            assert time.monotonic() < deadline, "mlflow ui did not answer /health in 60 s"
            time.sleep(0.5)
        found = json.loads(http(f"{base}/api/2.0/mlflow/runs/search",
                                {"experiment_ids": [store["experiment_id"]]}))
        run_ids = {run["info"]["run_id"] for run in found.get("runs", [])}
        assert training_run["result"]["run_id"] in run_ids
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        try:
            server.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(server.pid, signal.SIGKILL)
            server.wait(timeout=10)
