"""Lazy re-exports of a subpackage's names (PEP 562), in the manner of scikit-image's
``lazy_loader``: ``safeinit.sim.simulate`` works, and importing ``safeinit.sim`` loads none of
its modules until a name is used.

Inside the package and the workflow, code imports a name from the module that defines it, never
from the subpackage (``tests/test_architecture.py`` checks it): the code dependencies of a rule
(:mod:`safeinit.core.codedeps`) follow import statements, and a name looked up through a
``__getattr__`` has none.
"""

from __future__ import annotations

import importlib
import sys
from typing import Callable, Mapping


def lazy_exports(package: str, exports: Mapping[str, str]) -> tuple[Callable, Callable, list[str]]:
    """``(__getattr__, __dir__, __all__)`` for the ``__init__`` of ``package``: each name of
    ``exports`` is read from its module (``{"simulate": "simulator"}``: from
    ``<package>.simulator``) on first use and then kept in the package's namespace."""
    exports = dict(exports)

    def __getattr__(name: str):
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{module}"), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(exports))

    return __getattr__, __dir__, sorted(exports)
