"""Largest argument counts of the functions in the package (``self``/``cls`` not counted).

Parses every module of ``src/safeinit`` with :mod:`ast` and prints the ``--top`` functions with
the most parameters (positional, keyword-only, ``*args``/``**kwargs`` each count one), marking
numba-compiled ones (decorated with ``njit``/``jit``). Issue 9's target: no function takes more
than eight; ``tests/test_signatures.py`` guards the numba kernels, the kernel modules and every
public function (estimators' ``__init__`` exempt).

    python tools/arg_counts.py [--top 15] [--root src/safeinit]
"""

from __future__ import annotations

import argparse
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "src" / "safeinit"


def argument_counts(root: Path = ROOT):
    """``[(count, module, function, is_numba)]`` for every function and method under ``root``."""
    rows = []
    for path in sorted(Path(root).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            a = node.args
            names = [p.arg for p in a.posonlyargs + a.args + a.kwonlyargs]
            names += [p.arg for p in (a.vararg, a.kwarg) if p is not None]
            if names and names[0] in ("self", "cls"):
                names = names[1:]
            numba = any("jit" in ast.unparse(d) for d in node.decorator_list)
            rows.append((len(names), path.stem, node.name, numba))
    return sorted(rows, key=lambda r: (-r[0], r[1], r[2]))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--top", type=int, default=15)
    parser.add_argument("--root", type=Path, default=ROOT)
    args = parser.parse_args()
    rows = argument_counts(args.root)
    numba_rows = [r for r in rows if r[3]]
    print(f"largest argument count: {rows[0][0]} ({rows[0][1]}.{rows[0][2]}); "
          f"numba kernels: {numba_rows[0][0]} ({numba_rows[0][1]}.{numba_rows[0][2]})")
    for count, module, name, numba in rows[:args.top]:
        print(f"{count:3d}  {module}.{name}{'  [numba]' if numba else ''}")


if __name__ == "__main__":
    main()
