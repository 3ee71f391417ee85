"""A registered model loads in a clean environment that holds only what the model declares: its
``requirements.txt`` (pinned) and its code path (the safeinit source shipped with the model).

Building that environment installs mlflow, scikit-learn, skops, numpy, scipy, pandas and pyarrow
from the package index: about 7 minutes on the shared 2-core CI machine (measured 2026-12-21),
far over the slow tier's budget, so the test runs only when asked: ``SAFEINIT_CLEAN_VENV=1``
builds a fresh virtual environment under the test's temporary folder; ``SAFEINIT_CLEAN_VENV=DIR``
uses (and, when missing, builds) the environment in ``DIR``, which must not contain safeinit.
The model is a scikit-learn one (``.skops``); a torch model declares ``torch`` as well (the same
mechanism, a 700 MB install more).
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from safeinit import models, tracking
from safeinit.features.paper_map import feature_names

pytestmark = pytest.mark.slow
ASKED = os.environ.get("SAFEINIT_CLEAN_VENV", "")

LOAD_AND_PREDICT = """
import json, sys
import mlflow, pandas as pd
try:
    import safeinit  # noqa: F401
    sys.exit("safeinit is installed in the clean environment: it proves nothing")
except ImportError:
    pass
model = mlflow.pyfunc.load_model(sys.argv[1])  # puts the model's code path on sys.path
example = json.load(open(sys.argv[2]))
frame = pd.DataFrame(example["data"], columns=example["columns"])
print(json.dumps([float(p) for p in model.predict(frame)]))
"""


def clean_venv(folder):
    """A virtual environment in ``folder`` (created with ``python -m venv`` if missing)."""
    python = Path(folder) / "bin" / "python"
    if not python.exists():
        subprocess.run([sys.executable, "-m", "venv", str(folder)], check=True, timeout=300)
    return python


@pytest.mark.skipif(not ASKED, reason="set SAFEINIT_CLEAN_VENV=1 (about 7 min: a pip install "
                                      "of the model's requirements)")
def test_a_registered_model_loads_with_only_its_declared_requirements(tmp_path):
    import mlflow

    uri = f"sqlite:///{tmp_path}/mlflow.db"
    tracking.init_store(uri, "clean-env")
    names = feature_names(3, "raw")
    rng = np.random.default_rng(0)
    X = rng.normal(size=(200, len(names)))
    y = (X[:, 0] > 0).astype(int)
    model = models.logistic_baseline().fit(X, y)
    path = models.save_model(model, tmp_path / "logistic.skops")
    run = tracking.TrainingRunRecord("train clean-env", "key-clean-env", {"model": "logistic"},
                                     [], {"val": {"auc": 1.0}}, {"size": 200}, path, names,
                                     input_example=X[:3])
    logged = tracking.log_training_run(uri, "clean-env", run, "safeinit-clean-env-logistic")
    local = Path(mlflow.artifacts.download_artifacts(artifact_uri=logged["model_uri"],
                                                     dst_path=str(tmp_path / "model")))
    requirements = local / "requirements.txt"
    declared = requirements.read_text().split()
    assert any(r.startswith("mlflow==") for r in declared) and not any(
        r.startswith("safeinit") for r in declared)  # safeinit comes as the code path

    python = clean_venv(tmp_path / "venv" if ASKED == "1" else ASKED)
    install = subprocess.run([str(python), "-m", "pip", "install", "-q", "-r", str(requirements)],
                             capture_output=True, text=True, timeout=3600)
    assert install.returncode == 0, install.stderr[-3000:]
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(MLFLOW_DISABLE_TELEMETRY="true", PATH=f"{python.parent}:/usr/bin:/bin")
    done = subprocess.run([str(python), "-c", LOAD_AND_PREDICT, str(local),
                           str(local / "input_example.json")], capture_output=True, text=True,
                          env=env, cwd=tmp_path, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    predicted = json.loads(done.stdout.strip().splitlines()[-1])
    np.testing.assert_allclose(predicted, model.predict_proba(X[:3])[:, 1], rtol=0, atol=1e-12)
