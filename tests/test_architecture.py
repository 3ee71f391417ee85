"""The package's house rules, read from its source: every module belongs to a layer, imports point
down the layers only, the import graph has no cycle, an import inside a function defers a heavy
dependency (torch, matplotlib, mlflow) and says so, and ``docs/ARCHITECTURE.md`` names every module.
"""

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "safeinit"

#: The layers, bottom first: a module may import from its own layer and the layers below it.
LAYERS = ("core", "reach", "sim", "datasets", "features", "models", "tracking", "selection",
          "evaluation", "studies", "report", "pipeline", "cli")
#: Third-party packages heavy enough to import on first use only: torch, matplotlib, mlflow,
#: scikit-learn and skops take seconds (the online call imports none of them); numba (with
#: scipy) is kept out of the light table and report jobs.
HEAVY = ("torch", "matplotlib", "mlflow", "numba", "sklearn", "skops")
#: Modules that import inside functions by design, with the reason.
DEFERRED_BY_DESIGN = {
    "safeinit.pipeline.compile_kernels": "each group of kernels compiles in its own process",
}


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def layer(name: str) -> str | None:
    parts = name.split(".")
    return parts[1] if len(parts) > 1 else None  # safeinit itself: no layer


def imports(path: Path, known: dict) -> list[tuple[str, int, bool, str]]:
    """``(imported module, line, inside a function, source line)`` of every safeinit import."""
    text = path.read_text(encoding="utf-8")
    lines = text.splitlines()
    tree = ast.parse(text)
    found = []

    def visit(node, in_function):
        for child in ast.iter_child_nodes(node):
            inner = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef))
            targets = []
            if isinstance(child, ast.Import):
                targets = [a.name for a in child.names]
            elif isinstance(child, ast.ImportFrom) and child.module and child.level == 0:
                base = child.module
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base
                           for a in child.names]
            elif isinstance(child, ast.ImportFrom) and child.level:
                raise AssertionError(f"{path}:{child.lineno}: relative import (use safeinit....)")
            for target in dict.fromkeys(targets):
                if target.split(".")[0] == "safeinit" or target.split(".")[0] in HEAVY:
                    found.append((target, child.lineno, in_function, lines[child.lineno - 1]))
            visit(child, inner)

    visit(tree, False)
    return found


def graph():
    known = modules()
    return known, {name: imports(path, known) for name, path in known.items()}


def heavy_modules(known, edges) -> set[str]:
    """Modules that import a heavy package at module level, directly or through modules they
    import at module level."""
    heavy = {name for name, found in edges.items()
             if any(t.split(".")[0] in HEAVY and not f for t, _, f, _ in found)}
    changed = True
    while changed:
        changed = False
        for name, found in edges.items():
            if name not in heavy and any(t in heavy and not f for t, _, f, _ in found):
                heavy.add(name)
                changed = True
    return heavy


def test_every_module_lies_in_a_layer():
    stray = [n for n in modules() if n != "safeinit" and layer(n) not in LAYERS]
    assert not stray, f"modules outside the layers {LAYERS}: {stray}"


def test_imports_point_down_the_layers():
    known, edges = graph()
    wrong = []
    for name, found in edges.items():
        if layer(name) is None:
            continue
        rank = LAYERS.index(layer(name))
        for target, line, _, _ in found:
            if target.split(".")[0] != "safeinit" or target == "safeinit":
                continue
            other = layer(target)
            if other in LAYERS and LAYERS.index(other) > rank:
                wrong.append(f"{name}:{line} imports {target} (layer {other} above {layer(name)})")
    assert not wrong, "\n".join(wrong)


def test_the_import_graph_has_no_cycle():
    known, edges = graph()
    succ = {n: sorted({t for t, *_ in found if t in known and t != n})
            for n, found in edges.items()}
    state, stack, cycles = {}, [], []

    def walk(node):
        state[node] = "open"
        stack.append(node)
        for nxt in succ[node]:
            if state.get(nxt) == "open":
                cycles.append(stack[stack.index(nxt):] + [nxt])
            elif nxt not in state:
                walk(nxt)
        stack.pop()
        state[node] = "done"

    for node in succ:
        if node not in state:
            walk(node)
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_an_import_inside_a_function_defers_a_heavy_dependency_and_says_so():
    known, edges = graph()
    heavy = heavy_modules(known, edges)
    wrong = []
    for name, found in edges.items():
        if name in DEFERRED_BY_DESIGN:
            continue
        for target, line, in_function, source in found:
            if not in_function or target.split(".")[0] in HEAVY:
                continue
            if target not in heavy:
                wrong.append(f"{name}:{line} imports {target} inside a function, yet importing "
                             "it costs no heavy dependency: import it at the top")
            elif "# lazy:" not in source:
                wrong.append(f"{name}:{line} defers {target} without a '# lazy: <reason>' comment")
    assert not wrong, "\n".join(wrong)


SUBPACKAGES = [n for n, p in modules().items() if p.name == "__init__.py" and n != "safeinit"]
#: the code of the package and the workflow (tests and users may import a subpackage's names)
INTERNAL = [PACKAGE, ROOT / "workflow" / "scripts", ROOT / "benchmarks", ROOT / "experiments"]


def test_code_imports_a_name_from_the_module_that_defines_it():
    """A subpackage re-exports its names lazily (safeinit.core.lazy), with no import statement a
    rule's code= hash could follow; so the package and the workflow import from the defining
    module (a submodule itself, ``from safeinit.reach import value_grid``, is fine)."""
    known = modules()
    wrong = []
    for folder in INTERNAL:
        for path in sorted(folder.rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.ImportFrom) and node.module in SUBPACKAGES:
                    wrong += [f"{path.relative_to(ROOT)}:{node.lineno}: from {node.module} import "
                              f"{a.name}" for a in node.names if f"{node.module}.{a.name}" not in known]
    assert not wrong, "import these from their defining modules:\n" + "\n".join(wrong)


def test_every_subpackage_re_exports_names_of_its_modules_lazily():
    import importlib
    import subprocess
    import sys

    for name in SUBPACKAGES:
        package = importlib.import_module(name)
        if name in ("safeinit.cli", "safeinit.selection.kinds"):  # programs; discovered selectors
            continue
        assert package.__all__, f"{name} re-exports nothing"
        for export in package.__all__:
            value = getattr(package, export)
            owner = getattr(value, "__module__", None)
            if owner is not None and not isinstance(value, (dict, tuple, str, int, float)):
                assert owner.startswith(name + "."), f"{name}.{export} comes from {owner}"
        with pytest.raises(AttributeError, match="has no attribute 'nonsense'"):
            getattr(package, "nonsense")
    # importing a subpackage loads none of its modules
    probe = ("import sys, safeinit.sim, safeinit.models, safeinit.selection, safeinit.evaluation; "
             "print(sorted(m for m in sys.modules if m.count('.') == 2 and m.split('.')[1] in "
             "('sim', 'models', 'selection', 'evaluation')))")
    loaded = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                            check=True).stdout.strip()
    assert loaded == "[]", loaded


def test_the_architecture_page_names_every_module_and_layer():
    page = (ROOT / "docs" / "ARCHITECTURE.md").read_text(encoding="utf-8")
    missing = [n for n in modules() if n != "safeinit" and f"`{n.split('.', 1)[1]}`" not in page]
    assert not missing, f"docs/ARCHITECTURE.md does not name {missing}"
    for name in LAYERS:
        assert re.search(rf"\b{name}\b", page), f"docs/ARCHITECTURE.md does not show layer {name}"


@pytest.mark.parametrize("bad, rule", [
    ("from safeinit.cli.choose import main\n", "imports_point_down"),
])
def test_the_rules_catch_a_violation(tmp_path, monkeypatch, bad, rule):
    """A planted import of a higher layer into ``core`` is caught (the checks can fail)."""
    planted = PACKAGE / "core" / "_planted_for_test.py"
    planted.write_text(bad)
    try:
        with pytest.raises(AssertionError, match="_planted_for_test"):
            test_imports_point_down_the_layers()
    finally:
        planted.unlink()


DOC_MODULE = re.compile(r"`(?:safeinit\.)?((?:core|reach|sim|datasets|features|models|tracking|selection|"
                        r"evaluation|studies|report|pipeline|cli)(?:\.[a-z_]+)*)[`.(]")
DOC_FILE = re.compile(r"`([A-Za-z_][\w/]*\.py)`")


def test_the_documents_name_modules_and_files_that_exist():
    """A module (`sim.scenarios`, `safeinit.models.set_network.SetNetworkRanker`) or a file
    (`run.py`) a user document names exists: a moved module leaves no stale name behind."""
    known = modules()
    files = {p.name for p in ROOT.rglob("*.py") if ".venv" not in p.parts} | \
        {str(p.relative_to(ROOT)) for p in ROOT.rglob("*.py") if ".venv" not in p.parts}
    from safeinit.pipeline.config_doc import schema_keys

    config_keys = {key for key, _ in schema_keys()}  # `evaluation.n_runs` is a key, not a module
    wrong = []
    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        text = doc.read_text(encoding="utf-8")
        for match in DOC_MODULE.finditer(text):
            if match.group(1) in config_keys or match.group(1).endswith(".py"):
                continue
            parts = match.group(1).split(".")
            # the longest prefix that is a module; what follows may be a name in it
            if not any(f"safeinit.{'.'.join(parts[:k])}" in known for k in range(len(parts), 0, -1)) \
                    or (len(parts) > 1 and f"safeinit.{parts[0]}" in known
                        and f"safeinit.{'.'.join(parts[:2])}" not in known
                        and (PACKAGE / parts[0]).is_dir()
                        and not hasattr(__import__(f"safeinit.{parts[0]}", fromlist=["x"]), parts[1])):
                wrong.append(f"{doc.name}: `{match.group(1)}`")
        wrong += [f"{doc.name}: `{m.group(1)}`" for m in DOC_FILE.finditer(text)
                  if m.group(1) not in files and m.group(1).rsplit("/", 1)[-1] not in files]
    assert not wrong, "names of no module or file:\n" + "\n".join(sorted(set(wrong)))
