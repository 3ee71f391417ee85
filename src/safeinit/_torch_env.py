"""Pin the CPU code paths of torch and MKL so that training gives the same bits on every machine.

torch picks its vectorised kernels (``ATEN_CPU_CAPABILITY``: default, avx2, avx512) and MKL its
BLAS code path (``MKL_CBWR``) from the CPU it runs on. The kernels sum in different orders, so
the same training run moves the MLP's weights differently on a machine with other SIMD units
(measured on the development machine: a small network trained for ten epochs with
``ATEN_CPU_CAPABILITY=default`` differs from ``avx2``/``avx512`` by up to 2.4e-7 in its weights, and
``MKL_CBWR`` AVX2 / AVX512 / COMPATIBLE give three more variants; issue 14 found a rebuild on a
second machine changing 6 of 30 learned table cells).

:func:`pin_kernels` sets, before torch is first imported (``safeinit/__init__.py`` calls it, and
every import of a ``safeinit`` module runs the package's ``__init__`` first):

- ``ATEN_CPU_CAPABILITY=default``: torch's plain (non-AVX) kernels, present on every x86-64 CPU;
- ``MKL_CBWR=COMPATIBLE``: MKL's conditional numerical reproducibility mode whose code path runs
  on every x86-64 CPU (Intel or AMD) and gives the same results on all of them.

Both override values already in the environment: a reproduction must not depend on a user's
shell. ``SAFEINIT_NATIVE_KERNELS=1`` turns the pin off (fastest kernels of this CPU; results may
then differ from the committed tables). What is not pinned: numpy/scipy's OpenBLAS (used by the
scikit-learn baselines' solvers) is loaded by numpy, usually before safeinit is imported, so it
cannot be pinned from here; the baselines never enter the tables (``evaluation.model`` picks the
candidate), only their training metrics.
"""

import os

PINNED_KERNELS = {"ATEN_CPU_CAPABILITY": "default", "MKL_CBWR": "COMPATIBLE"}
NATIVE_KERNELS_FLAG = "SAFEINIT_NATIVE_KERNELS"


def kernels_pinned() -> bool:
    """True unless ``SAFEINIT_NATIVE_KERNELS=1`` asks for this CPU's fastest kernels."""
    return os.environ.get(NATIVE_KERNELS_FLAG, "") != "1"


def pin_kernels() -> None:
    """Set the variables of :data:`PINNED_KERNELS` in ``os.environ`` (unless turned off)."""
    if kernels_pinned():
        os.environ.update(PINNED_KERNELS)


def check_torch_kernels(torch) -> None:
    """Raise ``RuntimeError`` if torch already chose other kernels than the pinned ones.

    torch reads ``ATEN_CPU_CAPABILITY`` at its first vectorised operation, so this catches a
    program that imported torch and computed with it before importing safeinit.
    """
    if not kernels_pinned():
        return
    capability = torch.backends.cpu.get_cpu_capability()
    if capability != "DEFAULT":
        raise RuntimeError(
            f"torch runs with CPU capability {capability}, but safeinit pins "
            f"ATEN_CPU_CAPABILITY=default so that results are the same on every machine: "
            f"import safeinit before using torch, or set ATEN_CPU_CAPABILITY=default and "
            f"MKL_CBWR=COMPATIBLE in the environment (or {NATIVE_KERNELS_FLAG}=1 to accept "
            f"machine-dependent results)")
