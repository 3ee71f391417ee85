"""Signatures stay small: parameters travel as named records (issue 9), not long lists.

Guards that every numba-compiled function of the package, and every function of the kernel
modules, takes at most eight arguments, and that no public function of any module does either
(``tools/arg_counts.py`` prints the counts). Exempt: private names (``_...``), which includes the
estimators' ``__init__`` (scikit-learn's convention: every hyper-parameter a keyword).
"""

import importlib.util
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "src" / "safeinit"
KERNEL_MODULES = ("pair_system", "dynamics", "hj_solver", "value_grid", "controller", "simulator",
                  "assignment")
LIMIT = 8


def _argument_counts(root=PACKAGE):
    """``tools/arg_counts.py``'s ``[(count, module, function, is_numba)]`` under ``root``."""
    spec = importlib.util.spec_from_file_location("arg_counts", REPO / "tools" / "arg_counts.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.argument_counts(root)


def _public_too_long(root=PACKAGE):
    """``"module.function: count arguments"`` of every public function over :data:`LIMIT`."""
    return [f"{module}.{name}: {count} arguments" for count, module, name, _ in _argument_counts(root)
            if count > LIMIT and not name.startswith("_")]


def test_no_kernel_takes_more_than_eight_arguments():
    too_long, n_numba = [], 0
    for count, module, name, numba in _argument_counts():
        n_numba += numba
        checked = numba or module in KERNEL_MODULES
        if checked and count > LIMIT:
            too_long.append(f"{module}.{name}: {count} arguments")
    assert n_numba >= 20, n_numba          # the parse found the kernels at all
    assert not too_long, too_long


def test_no_public_function_takes_more_than_eight_arguments():
    assert not _public_too_long(), _public_too_long()


def test_the_public_guard_fails_on_a_planted_nine_parameter_function(tmp_path):
    """Control: a public nine-parameter function (or method) is caught; a private one, an
    ``__init__`` and an eight-parameter one are not."""
    nine, eight = ", ".join(f"x{i}" for i in range(9)), ", ".join(f"x{i}" for i in range(8))
    (tmp_path / "planted.py").write_text(
        f"def planted({nine}):\n    pass\n"
        f"def _private({nine}):\n    pass\n"
        f"def fine({eight}):\n    pass\n"
        f"class Estimator:\n    def __init__(self, {nine}):\n        pass\n"
        f"    def method(self, *, {nine}):\n        pass\n")
    assert sorted(_public_too_long(tmp_path)) == ["planted.method: 9 arguments",
                                                  "planted.planted: 9 arguments"]


def test_the_guard_counts_arguments(tmp_path):
    """Control: the counter sees positional, keyword-only and starred parameters, not ``self``."""
    src = tmp_path / "m.py"
    src.write_text("class A:\n    def f(self, a, b=1, *c, d, **e):\n        pass\n"
                   "@njit(cache=True)\ndef g(" + ", ".join(f"x{i}" for i in range(9)) + "):\n"
                   "    pass\n")
    assert sorted((name, count, numba) for count, _, name, numba in _argument_counts(tmp_path)) \
        == [("f", 5, False), ("g", 9, True)]
