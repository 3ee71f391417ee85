"""Kernel signatures stay small: parameters travel as named records (issue 9), not long lists.

Guards that every numba-compiled function of the package, and every function of the kernel
modules, takes at most eight arguments (``benchmarks/arg_counts.py`` prints the counts). The
one exception is the solver's public entry point, whose keyword options mirror the config's
``value_grid`` section.
"""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "safeinit"
KERNEL_MODULES = ("pair_system", "dynamics", "hj_solver", "value_grid", "controller", "simulator",
                  "assignment")
EXCEPTIONS = {("hj_solver", "solve_value_grid")}
LIMIT = 8


def _functions(path):
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            a = node.args
            names = [p.arg for p in a.posonlyargs + a.args + a.kwonlyargs]
            names += [p.arg for p in (a.vararg, a.kwarg) if p is not None]
            if names and names[0] in ("self", "cls"):
                names = names[1:]
            numba = any("jit" in ast.unparse(d) for d in node.decorator_list)
            yield node.name, len(names), numba


def test_no_kernel_takes_more_than_eight_arguments():
    too_long, n_numba = [], 0
    for path in sorted(PACKAGE.glob("*.py")):
        for name, count, numba in _functions(path):
            n_numba += numba
            checked = numba or path.stem in KERNEL_MODULES
            if checked and (path.stem, name) not in EXCEPTIONS and count > LIMIT:
                too_long.append(f"{path.stem}.{name}: {count} arguments")
    assert n_numba >= 20, n_numba          # the parse found the kernels at all
    assert not too_long, too_long


def test_the_guard_counts_arguments(tmp_path):
    """Control: the counter sees positional, keyword-only and starred parameters, not ``self``."""
    src = tmp_path / "m.py"
    src.write_text("class A:\n    def f(self, a, b=1, *c, d, **e):\n        pass\n"
                   "@njit(cache=True)\ndef g(" + ", ".join(f"x{i}" for i in range(9)) + "):\n"
                   "    pass\n")
    assert sorted(_functions(src)) == [("f", 5, False), ("g", 9, True)]
