"""The machine a benchmark runs on, for the first line of its output: every timing names it."""

from __future__ import annotations

import os
import platform
from importlib import metadata


def cpu_description() -> str:
    """``"<model name> (family F, model M; AVX2|AVX-512|no AVX2), <n> cores"`` from
    ``/proc/cpuinfo`` (``platform.processor()`` where there is none)."""
    fields: dict[str, str] = {}
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as handle:
            for line in handle:
                key, _, value = line.partition(":")
                fields.setdefault(key.strip(), value.strip())
    except OSError:
        pass
    name = fields.get("model name") or platform.processor() or platform.machine()
    flags = set(fields.get("flags", "").split())
    simd = "AVX-512" if "avx512f" in flags else "AVX2" if "avx2" in flags else "no AVX2"
    detail = f"family {fields['cpu family']}, model {fields['model']}; " \
        if "cpu family" in fields and "model" in fields else ""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return f"{name} ({detail}{simd}), {cores} cores"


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
