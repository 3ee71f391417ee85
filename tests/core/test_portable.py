"""The same bits on every machine (safeinit.core.portable, safeinit.models.fixed_order).

A second machine is simulated by fresh interpreters whose environment makes the libraries choose
other CPU kernels, as another processor would: MKL's instruction sets and reproducibility modes,
oneDNN's ISA, numba compiling for a generic x86-64 CPU (no AVX, no FMA), OpenBLAS's Zen kernels,
two threads. ``tests/core/portable_probe.py`` trains every model kind there and prints digests of the
saved files and predictions; they must all agree. Settings the pin refuses (a conflicting
``ATEN_CPU_CAPABILITY``, ``NPY_DISABLE_CPU_FEATURES``, ``OPENBLAS_CORETYPE``) must fail with a
message naming the variable. ``tests/data/portable_models/`` holds network files trained on the
machine that committed them: a machine that retrains other bytes fails here.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from safeinit.core import portable as _portable
from safeinit.models.fixed_order import FixedOrderLinear, fixed_order_linear

ROOT = Path(__file__).resolve().parents[2]
PROBE = ROOT / "tests" / "core" / "portable_probe.py"
COMMITTED = ROOT / "tests" / "data" / "portable_models"
PINNED = ("ATEN_CPU_CAPABILITY", "NPY_DISABLE_CPU_FEATURES", "OPENBLAS_CORETYPE",
          "NUMBA_DISABLE_INTEL_SVML", "MKL_CBWR", "MKL_ENABLE_INSTRUCTIONS", "MKL_DEBUG_CPU_TYPE",
          "ONEDNN_MAX_CPU_ISA", "NUMBA_CPU_NAME", _portable.NATIVE_KERNELS_FLAG, "MKL_VERBOSE",
          "ONEDNN_VERBOSE")

# what other machines would choose (each a fresh interpreter; threads: the networks' torch_threads)
MACHINES = {
    "mkl_sse42": {"MKL_ENABLE_INSTRUCTIONS": "SSE4_2"},
    "mkl_cnr_auto": {"MKL_CBWR": "AUTO"},
    "mkl_cnr_compatible": {"MKL_CBWR": "COMPATIBLE"},
    "mkl_intel_path": {"MKL_DEBUG_CPU_TYPE": "5"},
    "onednn_sse41": {"ONEDNN_MAX_CPU_ISA": "SSE41"},
    "numba_generic_cpu": {"NUMBA_CPU_NAME": "generic"},
    "openblas_zen": {"OPENBLAS_CORETYPE": "Zen"},
    "two_threads": {"threads": "2"},
}


def _env(extra):
    env = {k: v for k, v in os.environ.items() if k not in PINNED}
    env.update({k: v for k, v in extra.items() if k != "threads"})
    return env


def _probe(tmp_path, name, extra):
    out = subprocess.run([sys.executable, str(PROBE), str(tmp_path / name),
                          extra.get("threads", "1")], env=_env(extra), capture_output=True,
                         text=True, timeout=600, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1]), out.stderr


def _bad_setting(tmp_path, extra):
    return subprocess.run([sys.executable, str(PROBE), str(tmp_path / "bad")], env=_env(extra),
                          capture_output=True, text=True, timeout=600, cwd=ROOT)


@pytest.mark.slow
def test_every_model_has_the_same_bits_under_other_cpu_kernels(tmp_path):
    from concurrent.futures import ThreadPoolExecutor

    # two probes at a time (a probe trains on one thread; the machine has two cores)
    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {name: pool.submit(_probe, tmp_path, name, extra)
                   for name, extra in {"reference": {}, **MACHINES}.items()}
        probed = {name: future.result()[0] for name, future in futures.items()}
    reference = probed["reference"]
    for name, extra in MACHINES.items():
        result = probed[name]
        if "threads" in extra:  # the file records the thread count: weights and scores agree
            result = {k: v for k, v in result.items() if not k.endswith("_file")}
            expected = {k: v for k, v in reference.items() if not k.endswith("_file")}
        else:
            expected = reference
        assert result == expected, name


@pytest.mark.slow
def test_training_and_scoring_call_no_mkl_or_onednn(tmp_path):
    """No MKL or oneDNN routine runs while the networks train and score (their verbose modes log
    every call); the control shows the logs would show one."""
    _, log = _probe(tmp_path, "verbose", {"MKL_VERBOSE": "1", "ONEDNN_VERBOSE": "all"})
    assert "MKL_VERBOSE" not in log and "onednn_verbose" not in log, log[-2000:]
    control = subprocess.run(
        [sys.executable, "-c", "import safeinit, torch; torch.ones(64, 64) @ torch.ones(64, 64)"],
        env=_env({"MKL_VERBOSE": "1"}), capture_output=True, text=True, timeout=120)
    assert "MKL_VERBOSE" in control.stdout + control.stderr


@pytest.mark.slow
@pytest.mark.parametrize("variable, value", [("ATEN_CPU_CAPABILITY", "avx2"),
                                             ("NPY_DISABLE_CPU_FEATURES", "AVX2"),
                                             ("OPENBLAS_CORETYPE", "Sandybridge")])
def test_a_conflicting_dispatch_variable_is_refused_before_training(tmp_path, variable, value):
    if variable != "ATEN_CPU_CAPABILITY" and "OPENBLAS_CORETYPE" not in \
            _portable.portable_environment():
        pytest.skip("numpy and OpenBLAS are pinned on x86-64 CPUs with AVX2 and FMA only")
    out = _bad_setting(tmp_path, {variable: value})
    assert out.returncode != 0
    assert "PortableKernelsError" in out.stderr
    assert f"{variable}={value!r} is set, safeinit needs {variable}=" in out.stderr
    assert _portable.NATIVE_KERNELS_FLAG in out.stderr and "Traceback" in out.stderr


@pytest.mark.slow
def test_native_kernels_accept_the_variable_and_change_the_bits(tmp_path):
    """Control for the matrix above: it can fail. With SAFEINIT_NATIVE_KERNELS=1 nothing is
    pinned, and torch's AVX2 kernels give the networks other weights than the portable ones."""
    if "avx2" not in Path("/proc/cpuinfo").read_text():
        pytest.skip("needs a CPU with AVX2")
    reference, _ = _probe(tmp_path, "reference", {})
    native, _ = _probe(tmp_path, "native", {_portable.NATIVE_KERNELS_FLAG: "1",
                                            "ATEN_CPU_CAPABILITY": "avx2"})
    assert native["mlp_weights"] != reference["mlp_weights"]
    assert native["set_net_weights"] != reference["set_net_weights"]


def test_torch_used_before_safeinit_is_refused():
    script = ("import os; os.environ['ATEN_CPU_CAPABILITY'] = 'avx2'\n"
              "import torch; torch.ones(3) + 1\n"
              "os.environ.pop('ATEN_CPU_CAPABILITY')\n"
              "from safeinit.models import TorchMLPClassifier\n"
              "import numpy as np\n"
              "TorchMLPClassifier(epochs=1).fit(np.zeros((8, 2)), [0, 1] * 4)\n")
    if "avx2" not in Path("/proc/cpuinfo").read_text():
        pytest.skip("needs a CPU with AVX2")
    out = subprocess.run([sys.executable, "-c", script], env=_env({}), capture_output=True,
                         text=True, timeout=120)
    assert out.returncode != 0
    assert "torch runs with CPU capability AVX2" in out.stderr
    assert "ATEN_CPU_CAPABILITY=default" in out.stderr


def test_the_committed_network_files_retrain_to_the_same_bytes(tmp_path):
    """tests/data/portable_models/ was written by ``portable_probe.py --write`` on the machine
    that committed it; this machine must train the same bytes."""
    sys.path.insert(0, str(PROBE.parent))
    try:
        import portable_probe
    finally:
        sys.path.remove(str(PROBE.parent))
    portable_probe.main(tmp_path / "probe", 1)
    for name in ("mlp.pt", "set_net.pt"):
        assert (tmp_path / "probe" / name).read_bytes() == (COMMITTED / name).read_bytes(), name


def test_native_runs_are_tagged(monkeypatch):
    from safeinit.tracking import KERNELS_TAG, kernel_tags

    monkeypatch.delenv(_portable.NATIVE_KERNELS_FLAG, raising=False)
    assert kernel_tags() == {KERNELS_TAG: "portable"}
    monkeypatch.setenv(_portable.NATIVE_KERNELS_FLAG, "1")
    assert kernel_tags() == {KERNELS_TAG: "native"}
    assert _portable.portable_kernel_problems(torch) == []


def test_conflicts_are_recorded_not_overridden(monkeypatch):
    monkeypatch.delenv(_portable.NATIVE_KERNELS_FLAG, raising=False)
    monkeypatch.setenv("ATEN_CPU_CAPABILITY", "AVX512")
    monkeypatch.setenv("NUMBA_DISABLE_INTEL_SVML", "1")
    try:
        _portable.pin_kernels()
        assert os.environ["ATEN_CPU_CAPABILITY"] == "AVX512"
        problems = _portable.portable_kernel_problems()
        assert problems[0].startswith("ATEN_CPU_CAPABILITY='AVX512' is set")
        with pytest.raises(_portable.PortableKernelsError, match="ATEN_CPU_CAPABILITY"):
            _portable.check_portable_kernels()
    finally:
        monkeypatch.setenv("ATEN_CPU_CAPABILITY", "default")
        _portable.pin_kernels()
    assert _portable.portable_kernel_problems(torch) == []


def test_fixed_order_linear_is_nn_linear_up_to_rounding_and_sums_in_index_order():
    rng = np.random.default_rng(0)
    x = torch.as_tensor(rng.normal(size=(5, 7, 9)), dtype=torch.float32).requires_grad_(True)
    layer = FixedOrderLinear(9, 4)
    with torch.no_grad():
        layer.weight.copy_(torch.as_tensor(rng.normal(size=(4, 9))))
        layer.bias.copy_(torch.as_tensor(rng.normal(size=4)))
    reference = torch.nn.Linear(9, 4)
    reference.load_state_dict(layer.state_dict())
    y, y_ref = layer(x), reference(x)
    assert y.shape == (5, 7, 4)
    torch.testing.assert_close(y, y_ref, rtol=1e-5, atol=1e-5)
    # the forward sum of one output, bias first and then input by input, in float32
    xs, w, b = x.detach().numpy(), layer.weight.detach().numpy(), layer.bias.detach().numpy()
    total = np.float32(b[2])
    for f in range(9):
        total = np.float32(total + np.float32(xs[1, 3, f] * w[2, f]))
    assert y[1, 3, 2].item() == total
    g = torch.as_tensor(rng.normal(size=(5, 7, 4)), dtype=torch.float32)
    grads = torch.autograd.grad(y, (x, layer.weight, layer.bias), g)
    refs = torch.autograd.grad(y_ref, (x, reference.weight, reference.bias), g)
    for got, want in zip(grads, refs):
        torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-5)
    with pytest.raises(TypeError, match="float32"):
        fixed_order_linear(x.double(), layer.weight, layer.bias)


def test_a_process_that_imports_safeinit_first_runs_the_pinned_numpy_and_openblas_kernels():
    """What the logistic baseline's selector row and the paper features are computed with: in a
    pipeline job (safeinit imported before numpy) OpenBLAS runs its Haswell kernels and numpy no
    AVX-512 loop."""
    if "OPENBLAS_CORETYPE" not in _portable.portable_environment():
        pytest.skip("numpy and OpenBLAS are pinned on x86-64 CPUs with AVX2 and FMA only")
    script = ("import safeinit, numpy\n"
              "from threadpoolctl import threadpool_info\n"
              "from numpy._core._multiarray_umath import __cpu_features__\n"
              "print([i['architecture'] for i in threadpool_info() "
              "if i['internal_api'] == 'openblas'], __cpu_features__['X86_V4'])\n")
    out = subprocess.run([sys.executable, "-c", script], env=_env({}), capture_output=True,
                         text=True, timeout=120, check=True).stdout.split("]")
    assert out[0].strip("[ '") == "Haswell" and out[1].strip() == "False", out


# numeric libraries whose CPU kernels safeinit pins (or that load numpy)
_PINNED_LIBRARIES = {"numpy", "pandas", "torch", "scipy", "sklearn", "matplotlib", "mlflow",
                     "numba", "skops", "threadpoolctl", "pyarrow"}


def _module_level_imports(path):
    """``(line, top-level package)`` of the module-level absolute imports of ``path``, in order."""
    import ast

    found = []
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name.split(".")[0]) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.lineno, node.module.split(".")[0]))
    return found


def test_every_entry_point_imports_safeinit_before_numpy_and_torch():
    """A script, benchmark, experiment, tool, probe or the tests' conftest that loads numpy (or a
    library that loads it) before safeinit runs numpy's own choice of loops: on a CPU with AVX-512
    its AVX-512 ones, and every fit is refused (PortableKernelsError). The order is read from the
    source, so a machine without AVX-512 catches it too. Not checked: the test modules and their
    ``tests/_*.py`` helpers (pytest imports tests/conftest.py, checked, before them) and the rule
    scripts (every job is started by a Snakemake process that has read workflow/rules/common.smk,
    which imports safeinit and so sets the variables the job inherits)."""
    tracked = subprocess.run(["git", "ls-files", "*.py"], cwd=ROOT, capture_output=True,
                             text=True, check=True).stdout.split()
    late = []
    for name in tracked:
        path = Path(name)
        if path.parts[0] == "src" or path.parts[:2] == ("workflow", "scripts") or \
                path.parts[0] == "tests" and (path.name.startswith("test_") or path.name.startswith("_")):
            continue
        imports = _module_level_imports(ROOT / path)
        heavy = [line for line, top in imports if top in _PINNED_LIBRARIES]
        first = next((line for line, top in imports if top == "safeinit"), None)
        if heavy and (first is None or first > heavy[0]):
            late.append(f"{name}:{heavy[0]}")
    assert "tests/conftest.py" in tracked and late == [], late
