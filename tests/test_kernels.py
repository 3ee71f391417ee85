"""Training is reproducible across machines: torch's and MKL's CPU code paths are pinned.

A second machine is simulated by starting fresh interpreters whose environment asks torch and
MKL for other kernels (``ATEN_CPU_CAPABILITY``, ``MKL_CBWR``), as a CPU with other SIMD units
would choose them. With the pin of ``safeinit._torch_env`` the predictions are bit-identical.
"""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

TRAIN_AND_SCORE = """
import hashlib
import numpy as np
from safeinit.models import TorchMLPClassifier
import torch
rng = np.random.default_rng(0)
X = rng.normal(size=(2000, 30))
y = (X[:, 0] + 0.5 * X[:, 1] * X[:, 2] + rng.normal(size=2000) > 0).astype(float)
model = TorchMLPClassifier(hidden_units=20, epochs=8, random_state=3).fit(X, y)
p = model.predict_proba(X)[:, 1]
print(torch.backends.cpu.get_cpu_capability(), hashlib.sha256(p.tobytes()).hexdigest())
"""

# what other machines would pick: no AVX, AVX2, AVX-512 kernels; MKL's AVX2 and AVX-512 paths
MACHINES = [{"ATEN_CPU_CAPABILITY": "default"}, {"ATEN_CPU_CAPABILITY": "avx2"},
            {"ATEN_CPU_CAPABILITY": "avx512"}, {"MKL_CBWR": "AVX2"}]


def _train_and_score(extra_env):
    env = {k: v for k, v in os.environ.items()
           if k not in ("ATEN_CPU_CAPABILITY", "MKL_CBWR", "SAFEINIT_NATIVE_KERNELS")}
    env.update(extra_env)
    out = subprocess.run([sys.executable, "-c", TRAIN_AND_SCORE], env=env, check=True,
                         capture_output=True, text=True, timeout=120).stdout.split()
    return out[0], out[1]


def test_predictions_identical_under_other_cpu_kernels():
    results = [_train_and_score(machine) for machine in MACHINES]
    assert {capability for capability, _ in results} == {"DEFAULT"}
    assert len({digest for _, digest in results}) == 1, results


def _cpu_flags():
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return set()
    match = re.search(r"^flags\s*:(.*)$", text, re.MULTILINE)
    return set(match.group(1).split()) if match else set()


@pytest.mark.skipif("avx2" not in _cpu_flags(), reason="needs a CPU with AVX2 to show the effect")
def test_without_the_pin_kernels_change_the_predictions():
    """Control: the experiment above can fail. With SAFEINIT_NATIVE_KERNELS=1 (no pin), torch's
    plain kernels and its AVX2 kernels give different predictions on this CPU."""
    native = {"SAFEINIT_NATIVE_KERNELS": "1"}
    plain = _train_and_score(dict(native, ATEN_CPU_CAPABILITY="default"))
    avx2 = _train_and_score(dict(native, ATEN_CPU_CAPABILITY="avx2"))
    assert plain[0] == "DEFAULT" and avx2[0] == "AVX2"
    assert plain[1] != avx2[1]
