"""The MLflow UI as a user sees it: headless Chromium screenshots of the runs table, the chart
view of the selectors' summary runs (p_s against N), one training run, the registered models page
and one registered version of a small store, and the rendered DOM lists the runs, the charts, the
models and the version's tags.

Chromium is Debian's ``chromium`` (``.ci/run`` installs it; this test installs it with apt-get when
it is missing and skips, saying why, only where apt itself is unavailable). Set
``SAFEINIT_UI_SCREENSHOTS=DIR`` to keep the screenshots; ``SAFEINIT_UI_SCREENSHOTS=docs/img``
renews the ones that docs/operations.md shows (``mlflow_<view>.png``).
"""

import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from _procs import stop_process_group
from safeinit import models, tracking
from safeinit.features.paper_map import feature_names

pytestmark = pytest.mark.slow
EXPERIMENT = "ui-test"
BUDGET_MS = 20000  # --virtual-time-budget: the UI's scripts and API calls settle well within it
LIMIT_S = 75  # a Chromium run takes about 6 s; one still running after this hangs
ATTEMPTS = 4


def chromium():
    found = shutil.which("chromium")
    if found:
        return found
    if shutil.which("apt-get") is None:
        pytest.skip("chromium is not installed and apt-get is unavailable to install it")
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    for cmd in (["apt-get", "update"], ["apt-get", "install", "-y", "chromium"]):
        done = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=900)
        assert done.returncode == 0, f"{' '.join(cmd)} failed:\n{done.stderr[-2000:]}"
    return shutil.which("chromium")


def free_loopback_port():
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    root = tmp_path_factory.mktemp("ui")
    uri = f"sqlite:///{root}/mlflow.db"
    experiment_id = tracking.init_store(uri, EXPERIMENT)
    rng = np.random.default_rng(0)
    names = feature_names(3, "raw")
    X = rng.normal(size=(300, len(names)))
    y = (X[:, 0] > 0).astype(int)
    logged = {}
    train, val = models.validation_split(len(y), 0.2, 0)
    for kind, model in (("mlp", models.TorchMLPClassifier(hidden_units=4, epochs=3,
                                                          validation_fraction=0.2)),
                        ("logistic", models.logistic_baseline())):
        history = models.fit_on_split(model, X, y, train, val)
        path = models.save_model(model, root / f"{kind}{models.MODEL_FILE_SUFFIXES[kind]}",
                                 history=history)
        name = f"safeinit-v6_r4-N3-{kind}"
        run = tracking.TrainingRunRecord(
            f"train v6_r4 N3 {kind}", f"key-{kind}", {"model": kind}, history,
            {"val": models.classification_metrics(y[val], model.predict_proba(X[val]))},
            {"size": 300}, path, names,
            dataset=tracking.DatasetRecord("runs v6_r4 N3", str(root), "5e" * 32, 300),
            input_example=X[:2])
        logged[kind] = tracking.log_training_run(
            uri, EXPERIMENT, run, name, description=f"{kind} of the UI test",
            version_tags={"setting": "v6_r4", "n_vehicles": 3, "model": kind,
                          "git_commit": "0123abcd" * 5, "data.size": 300})
    cells = [{"setting": "v6_r4", "n_vehicles": 3, "n_fixed": f, "n_runs": 20,
              "learned_n_success": 16 - f, "random_n_success": 12 - f,
              "expected_random_n_success": 12.5 - f, "oracle_n_success": 19 - f}
             for f in range(3)]
    metrics, series, rows = tracking.evaluation_summary(cells)
    run = tracking.EvaluationRunRecord("evaluate v6_r4 N3", "key-eval", metrics, series=series,
                                       params={"setting": "v6_r4", "n_vehicles": 3},
                                       tables={"cells": rows})
    tracking.log_evaluation_run(uri, EXPERIMENT, run, model_name=logged["mlp"]["registered_name"],
                                model_version=logged["mlp"]["model_version"])
    # one summary run per selector: pooled metrics, p_s and gap closed against N (step = N)
    selectors = {}
    for name, level in (("paper_mlp", 70.0), ("interaction_gbm", 80.0), ("rollout", 95.0)):
        by_n = {n: level - 4.0 * (n - 3) for n in (3, 4, 5, 6)}
        run = tracking.EvaluationRunRecord(
            f"select v6_r4 {name}", f"key-select-{name}",
            {"p_s": level - 6.0, "gap_closed": level / 100 - 0.3, "violations_per_run": 0.2},
            params={"setting": "v6_r4", "selector": name},
            series={"by_N.p_s": by_n, "by_N.gap_closed": {n: v / 100 - 0.3 for n, v in by_n.items()}},
            tags={"safeinit.stage": "selector_evaluation", "safeinit.selector": name})
        selectors[name] = tracking.log_evaluation_run(uri, EXPERIMENT, run)["run_id"]
    return {"root": root, "uri": uri, "experiment_id": experiment_id, "logged": logged,
            "selectors": selectors}


@pytest.fixture(scope="module")
def ui(store):
    port = free_loopback_port()
    env = dict(os.environ, MLFLOW_SERVER_ENABLE_JOB_EXECUTION="false",
               MLFLOW_DISABLE_TELEMETRY="true")
    # the server logs every request: to a file, never to a pipe nobody reads (once the pipe's
    # 64 KB fill, the server blocks on its next log line and every page after hangs)
    log = store["root"] / "mlflow-ui.log"
    with open(log, "wb") as sink:
        server = subprocess.Popen(
            [str(Path(sys.executable).with_name("mlflow")), "ui", "--backend-store-uri",
             store["uri"], "--host", "127.0.0.1", "--port", str(port), "--workers", "1"],
            env=env, stdout=sink, stderr=subprocess.STDOUT, start_new_session=True)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 120
        while True:
            assert server.poll() is None, log.read_text(errors="replace")[-2000:]
            try:
                with urllib.request.urlopen(f"{base}/health", timeout=2) as answer:
                    if answer.read().decode().strip() == "OK":
                        break
            except OSError:
                pass
            assert time.monotonic() < deadline, "mlflow ui did not answer /health in 120 s"
            time.sleep(0.5)
        yield base
    finally:
        stop_process_group(server)


def run_chromium(args, limit_s):
    """``(returncode, stdout, stderr)`` of one headless Chromium command, or None when it is
    still running after ``limit_s`` seconds (then it is killed with its process group)."""
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        stdout, stderr = proc.communicate(timeout=limit_s)
    except subprocess.TimeoutExpired:
        stop_process_group(proc, grace=5)
        proc.communicate()
        return None
    return proc.returncode, stdout, stderr


def render(browser, url, tmp_path, expect, screenshot):
    """The page's DOM once it shows every string of ``expect``, and a PNG of it at
    ``screenshot``. Chromium runs the page's scripts for ``--virtual-time-budget`` (the data the
    UI fetches arrive within it); now and then a Chromium never finishes that budget and hangs,
    so each run is cut off after ``LIMIT_S`` and the page tried again, up to ``ATTEMPTS`` times."""
    import tempfile

    def command(*what):
        # a fresh profile per browser: a second Chromium on the profile of one that has not quite
        # exited hands its work to that one (the profile's singleton lock) and can hang there
        profile = tempfile.mkdtemp(prefix="chromium-profile-", dir=tmp_path)
        return [browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                f"--user-data-dir={profile}", "--window-size=1600,900",
                f"--virtual-time-budget={BUDGET_MS}", *what, url]

    tried = []
    for _ in range(ATTEMPTS):
        done = run_chromium(command("--dump-dom"), LIMIT_S)
        if done is None or done[0] != 0 or not all(s in done[1] for s in expect):
            tried.append("hung" if done is None else
                         f"exit {done[0]}, missing {[s for s in expect if s not in done[1]]}")
            continue
        shot = run_chromium(command(f"--screenshot={screenshot}"), LIMIT_S)
        if shot is None or shot[0] != 0 or not is_rendered_png(screenshot):
            tried.append("the screenshot hung or is blank")
            continue
        keep = os.environ.get("SAFEINIT_UI_SCREENSHOTS")
        if keep:
            Path(keep).mkdir(parents=True, exist_ok=True)
            shutil.copy(screenshot, Path(keep) / f"mlflow_{screenshot.name}")
        return done[1]
    raise AssertionError(f"{url} never showed {expect}: " + "; ".join(tried))


def is_rendered_png(path):
    data = path.read_bytes()
    return data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000  # a blank page is ~5 KB


def test_ui_shows_the_runs_a_training_run_and_the_registered_models(store, ui, tmp_path):
    browser = chromium()
    experiment = store["experiment_id"]
    render(browser, f"{ui}/#/experiments/{experiment}/runs", tmp_path,
           ["train v6_r4 N3 mlp", "train v6_r4 N3 logistic", "evaluate v6_r4 N3",
            "select v6_r4 paper_mlp"], tmp_path / "runs.png")
    # the chart view of the selector runs: p_s and gap closed against N, one line per selector
    render(browser, f"{ui}/#/experiments/{experiment}/runs?compareRunsMode=CHART"
                    f"&searchFilter=tags.%60safeinit.stage%60%20%3D%20%27selector_evaluation%27",
           tmp_path, ["by_N.p_s", "by_N.gap_closed"]
           + [f"select v6_r4 {name}" for name in store["selectors"]], tmp_path / "charts.png")
    mlp = store["logged"]["mlp"]
    # the training run page: its name, metrics and registered model
    render(browser, f"{ui}/#/experiments/{experiment}/runs/{mlp['run_id']}", tmp_path,
           ["train v6_r4 N3 mlp", "val.auc", "train_loss", "safeinit-v6_r4-N3-mlp"],
           tmp_path / "training_run.png")
    render(browser, f"{ui}/#/models", tmp_path,
           [f"safeinit-v6_r4-N3-{kind}" for kind in ("mlp", "logistic")], tmp_path / "models.png")
    # a registered version: its tags (setting, N, commit) and its source run
    render(browser, f"{ui}/#/models/{mlp['registered_name']}/versions/{mlp['model_version']}",
           tmp_path, ["git_commit", "0123abcd" * 5, "n_vehicles", "train v6_r4 N3 mlp"],
           tmp_path / "model_version.png")
    for name in ("runs.png", "charts.png", "training_run.png", "models.png", "model_version.png"):
        assert is_rendered_png(tmp_path / name), name
