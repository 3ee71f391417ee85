"""Pin the CPU code paths of torch, numpy, OpenBLAS and numba, so that every result has the same
bits on every x86-64 machine with AVX2 and FMA.

``docs/method.md`` ("The same bits on every machine") has the evidence. Libraries choose their
kernels by the CPU they run on, and kernels of other widths sum in other orders or use other
approximations of ``exp``, ``sin``, ``arctan2``:

- torch's ATen picks ``default``, ``avx2`` or ``avx512`` kernels (``ATEN_CPU_CAPABILITY``);
- numpy's ufuncs (``sin``, ``cos``, ``exp``, ``log``, ``arctan2``, ``log1p``, ...) have AVX-512
  loops (``X86_V4``, partly Intel's SVML) beside the AVX2 ones (``NPY_DISABLE_CPU_FEATURES``);
- numpy's OpenBLAS (``@``, ``dot``, the logistic baseline's solver) picks its kernels by the
  CPU (``OPENBLAS_CORETYPE``): Haswell, Zen and SkylakeX kernels sum in different orders;
- numba would call Intel's SVML for vectorised ``sin``/``exp`` where it is installed
  (``NUMBA_DISABLE_INTEL_SVML``).

MKL is not pinned: no MKL (or oneDNN) routine runs while safeinit trains or scores, because the
networks' linear layers are :class:`safeinit.models.fixed_order.FixedOrderLinear`.

:func:`pin_kernels` (called by ``safeinit/__init__.py``, before numpy, torch or numba is imported
by any safeinit module) sets each variable of :func:`portable_environment` that the environment
does not already hold. A variable that holds another value is left alone and reported:
:func:`check_portable_kernels`, called before anything trains, scores or runs as a pipeline job,
raises ``PortableKernelsError`` naming the variable, its value and the remedy. It also catches a
library that was loaded before safeinit with its own choice (torch's capability, numpy's AVX-512
loops, OpenBLAS's kernels). ``SAFEINIT_NATIVE_KERNELS=1`` turns all of this off (this CPU's
fastest kernels; results may differ from the committed tables, and every MLflow run records it).
"""

from __future__ import annotations

import functools
import os
import platform
import sys

NATIVE_KERNELS_FLAG = "SAFEINIT_NATIVE_KERNELS"

# OpenBLAS cores whose double-precision kernels are the Haswell ones (OpenBLAS builds its Zen
# target from the Haswell kernels; tests/core/test_portable.py checks that they give the same bits)
HASWELL_KERNELS = ("haswell", "zen")

_CONFLICTS: dict[str, str] = {}


def kernels_pinned() -> bool:
    """True unless ``SAFEINIT_NATIVE_KERNELS=1`` asks for this CPU's fastest kernels."""
    return os.environ.get(NATIVE_KERNELS_FLAG, "") != "1"


@functools.lru_cache(maxsize=1)
def _x86_64_v3() -> bool:
    """True on an x86-64 CPU with AVX2 and FMA (read from ``/proc/cpuinfo``; False elsewhere)."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return False
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as handle:
            for line in handle:
                if line.startswith("flags"):
                    flags = set(line.split(":", 1)[1].split())
                    return {"avx2", "fma", "bmi2"} <= flags
    except OSError:
        return False
    return False


def portable_environment() -> dict[str, str]:
    """The variables :func:`pin_kernels` sets on this machine, with their values: torch's and
    numba's everywhere, numpy's and OpenBLAS's on x86-64 CPUs with AVX2 and FMA (on others the
    AVX2 kernels cannot run, and results are not claimed to match)."""
    env = {"ATEN_CPU_CAPABILITY": "default", "NUMBA_DISABLE_INTEL_SVML": "1"}
    if _x86_64_v3():
        env.update(NPY_DISABLE_CPU_FEATURES="X86_V4", OPENBLAS_CORETYPE="Haswell")
    return env


def pin_kernels() -> None:
    """Set every variable of :func:`portable_environment` that the environment lacks; record
    those that hold another value (:func:`check_portable_kernels` reports them)."""
    _CONFLICTS.clear()
    if not kernels_pinned():
        return
    for name, value in portable_environment().items():
        held = os.environ.get(name)
        if held is None or held == "":
            os.environ[name] = value
        elif not _same_kernels(name, held, value):
            _CONFLICTS[name] = held


def _same_kernels(name: str, held: str, value: str) -> bool:
    """Whether ``name=held`` runs the same kernels as ``name=value``."""
    if name == "OPENBLAS_CORETYPE":
        return held.strip().lower() in HASWELL_KERNELS
    return held.strip().lower() == value.lower()


class PortableKernelsError(RuntimeError):
    """A library runs kernels other than the pinned ones, so results would depend on the CPU."""


def portable_kernel_problems(torch=None) -> list[str]:
    """What stands between this process and the pinned kernels, one sentence each (empty: all
    pinned, or ``SAFEINIT_NATIVE_KERNELS=1``). ``torch``: the module, when the caller uses it."""
    if not kernels_pinned():
        return []
    wanted = portable_environment()
    problems = [f"{name}={held!r} is set, safeinit needs {name}={wanted[name]}"
                for name, held in _CONFLICTS.items()]
    if torch is not None and "ATEN_CPU_CAPABILITY" not in _CONFLICTS:
        capability = torch.backends.cpu.get_cpu_capability()
        if capability != "DEFAULT":
            problems.append(f"torch runs with CPU capability {capability} (it was used before "
                            f"safeinit was imported), safeinit needs ATEN_CPU_CAPABILITY=default")
    if "numpy" in sys.modules and "NPY_DISABLE_CPU_FEATURES" in wanted \
            and "NPY_DISABLE_CPU_FEATURES" not in _CONFLICTS:
        from numpy._core._multiarray_umath import __cpu_features__

        if __cpu_features__.get("X86_V4", False):
            problems.append("numpy runs its AVX-512 loops (it was imported before safeinit), "
                            "safeinit needs NPY_DISABLE_CPU_FEATURES=X86_V4")
    if "numpy" in sys.modules and "OPENBLAS_CORETYPE" in wanted \
            and "OPENBLAS_CORETYPE" not in _CONFLICTS:
        cores = _openblas_cores()
        foreign = sorted(core for core in cores if core.lower() not in HASWELL_KERNELS)
        if foreign:
            problems.append(f"numpy's OpenBLAS runs its {', '.join(foreign)} kernels (numpy was "
                            f"imported before safeinit), safeinit needs OPENBLAS_CORETYPE=Haswell")
    return problems


@functools.lru_cache(maxsize=1)
def _openblas_cores() -> tuple[str, ...]:
    """The core types of the OpenBLAS libraries loaded in this process (threadpoolctl; a few ms,
    so asked once: numpy's OpenBLAS chose its kernels when it loaded and keeps them)."""
    from threadpoolctl import threadpool_info

    return tuple(str(info.get("architecture")) for info in threadpool_info()
                 if info.get("internal_api") == "openblas" and info.get("architecture"))


def check_portable_kernels(torch=None) -> None:
    """Raise :class:`PortableKernelsError` if any library would run other kernels than the
    pinned ones (:func:`portable_kernel_problems`), naming the variables and the remedy."""
    problems = portable_kernel_problems(torch)
    if problems:
        names = " ".join(f"{k}={v}" for k, v in portable_environment().items())
        raise PortableKernelsError(
            "results would depend on this CPU: " + "; ".join(problems) + ". Remedy: unset the "
            f"variables named (safeinit sets them itself), or start Python with {names} and "
            f"import safeinit before numpy and torch; or set {NATIVE_KERNELS_FLAG}=1 to accept "
            f"machine-dependent results (MLflow runs are then tagged native_kernels=1)")
