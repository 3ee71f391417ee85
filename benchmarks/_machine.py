"""The machine a benchmark runs on, for the first line of its output: every timing names it."""

from __future__ import annotations

import os
import platform
from importlib import metadata


def _cpuinfo() -> dict[str, str]:
    """The first processor's fields of ``/proc/cpuinfo`` (empty where there is none)."""
    fields: dict[str, str] = {}
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as handle:
            for line in handle:
                key, _, value = line.partition(":")
                fields.setdefault(key.strip(), value.strip())
    except OSError:
        pass
    return fields


def cpu_model() -> str:
    """The CPU's model name (``platform.processor()`` where ``/proc/cpuinfo`` has none)."""
    return _cpuinfo().get("model name") or platform.processor() or platform.machine()


def core_count() -> int:
    """Cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def cpu_description() -> str:
    """``"<model name> (family F, model M; AVX2|AVX-512|no AVX2), <n> cores"`` from
    ``/proc/cpuinfo`` (``platform.processor()`` where there is none)."""
    fields = _cpuinfo()
    name = cpu_model()
    flags = set(fields.get("flags", "").split())
    simd = "AVX-512" if "avx512f" in flags else "AVX2" if "avx2" in flags else "no AVX2"
    detail = f"family {fields['cpu family']}, model {fields['model']}; " \
        if "cpu family" in fields and "model" in fields else ""
    return f"{name} ({detail}{simd}), {core_count()} cores"


def machine_line() -> str:
    """One line: CPU, cores, OS, Python and the versions of the numeric libraries."""
    versions = []
    for package in ("numpy", "numba", "torch", "scikit-learn"):
        try:
            versions.append(f"{package} {metadata.version(package)}")
        except metadata.PackageNotFoundError:
            pass
    return (f"machine: {cpu_description()}, {platform.system()} {platform.release()}, "
            f"Python {platform.python_version()}, {', '.join(versions)}")


def machine_record() -> dict:
    """The machine as a JSON record: CPU model, cores, the description of
    :func:`cpu_description`, the operating system and :func:`machine_line`."""
    return {"cpu_model": cpu_model(), "cores": core_count(), "description": cpu_description(),
            "system": f"{platform.system()} {platform.release()}", "host": platform.node(),
            "line": machine_line()}
