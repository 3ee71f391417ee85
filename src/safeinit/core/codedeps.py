"""Code dependencies from the package's import graph: rule code hashes and the numba cache folder.

What a piece of code depends on is read from its imports, never listed by hand:

- **A rule's code hash** (:func:`code_hash`, the ``code=`` param of every rule in
  ``workflow/rules/``): the content hash of the rule's script, of the script helpers it imports
  from (``workflow/scripts/_common.py``), and of every package module it imports, transitively. A
  package module counts with all its imports, at module level or inside functions (relative or
  absolute); a helper counts with its module-level imports and those inside the functions the
  script imports from it (a helper is a toolbox: a script that only logs does not depend on the
  simulator because another helper function sets one up). Importing ``safeinit.x`` runs
  ``safeinit/__init__.py`` too, so it is part of every closure. Editing a module reruns exactly
  the rules whose scripts reach it; touching one reruns nothing (a hash in params, not an mtime).
- **The numba cache folder** (:func:`use_numba_cache_dir`, called by ``safeinit/__init__.py``):
  numba (``cache=True``) checks only the source file of a cached function, yet the machine code
  it stores contains the functions it calls from other files. The kernel modules (every package
  module that imports numba, and transitively what they import) are hashed into the name of the
  cache folder, so an edit of any of them makes numba compile afresh into a new folder, while an
  unchanged tree loads the kernels from the folder of its hash (numba's public
  ``NUMBA_CACHE_DIR``). New kernel modules are covered without any list to edit.

Imports are found by their statements (``import``/``from ... import`` lines, each parsed with
:mod:`ast`; a test checks they equal a full :func:`ast.parse` walk on every file of the package
and the scripts). Dynamic imports (``importlib.import_module``) are not seen, but for one case: a
package whose ``__init__`` says ``DISCOVERS_ITS_MODULES = True`` (the selector kinds, found by the
registry by listing their folder) counts as importing every module of its folder.
"""

from __future__ import annotations

import ast
import hashlib
import os
import re
import sys
from functools import lru_cache
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parents[1]

# One import statement per match: `from X import (a, b)` over several lines, or one line.
_IMPORT_STATEMENT = re.compile(
    r"^[ \t]*(?:from[ \t]+[.\w]+[ \t]+import[ \t]*(?:\([^)]*\)|[^\n]*(?:\\\n[^\n]*)*)"
    r"|import[ \t]+[^\n]*(?:\\\n[^\n]*)*)",
    re.MULTILINE)

# safeinit.use_numba_cache_dir: the folder under which the keyed numba cache folders lie. Unset,
# it is NUMBA_CACHE_DIR if the user set that, else the package's __pycache__; set by safeinit in
# os.environ so that a child process keeps the user's choice (its NUMBA_CACHE_DIR is safeinit's).
NUMBA_CACHE_BASE_VARIABLE = "SAFEINIT_NUMBA_CACHE_BASE"


@lru_cache(maxsize=None)
def _statements(path: str, mtime_ns: int, size: int) -> tuple:
    """The import statements (``ast.Import``/``ast.ImportFrom``) of one file, anywhere in it."""
    text = Path(path).read_text(encoding="utf-8")
    sources = [match.group(0).strip().replace("\\\n", " ")
               for match in _IMPORT_STATEMENT.finditer(text)]
    try:
        trees = [ast.parse("\n".join(sources))]  # one parse for the whole file
    except SyntaxError:  # prose in a docstring ("import the grid ..."): one by one, skipping it
        trees = []
        for source in sources:
            try:
                trees.append(ast.parse(source))
            except SyntaxError:
                continue
    return tuple(node for tree in trees for node in tree.body
                 if isinstance(node, (ast.Import, ast.ImportFrom)))


def import_statements(path) -> tuple:
    """``ast.Import``/``ast.ImportFrom`` nodes of every import statement of ``path`` (module level
    or inside functions), memoised on the file's modification time and size."""
    stat = os.stat(path)
    return _statements(str(path), stat.st_mtime_ns, stat.st_size)


def module_files(package_dir=PACKAGE_DIR) -> dict[str, Path]:
    """``{dotted name: file}`` of every module of the package in ``package_dir`` (its name is the
    package's), ``__init__.py`` files under their package's name, subpackages included."""
    package_dir = Path(package_dir)
    found, todo = {}, [(str(package_dir), package_dir.name)]
    while todo:
        folder, prefix = todo.pop()
        with os.scandir(folder) as entries:
            for entry in entries:
                if entry.name.endswith(".py"):
                    stem = entry.name[:-3]
                    found[prefix if stem == "__init__" else f"{prefix}.{stem}"] = entry.path
                elif entry.is_dir() and os.path.isfile(os.path.join(entry.path, "__init__.py")):
                    todo.append((entry.path, f"{prefix}.{entry.name}"))
    return {name: Path(found[name]) for name in sorted(found)}


def _with_parents(name: str) -> list[str]:
    """``a.b.c`` -> ``[a, a.b, a.b.c]``: importing a module runs its packages' ``__init__``."""
    parts = name.split(".")
    return [".".join(parts[:k]) for k in range(1, len(parts) + 1)]


def _targets(node, current: str | None, current_is_package: bool) -> list[str]:
    """Dotted names an import statement may load (a name imported from a package may be a
    submodule: ``from safeinit import figures``)."""
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    if node.level:
        if current is None:
            return []  # a relative import outside a package
        parts = current.split(".")
        if not current_is_package:
            parts = parts[:-1]
        if node.level > 1:
            parts = parts[:len(parts) - (node.level - 1)]
        base = ".".join(parts + ([node.module] if node.module else []))
    else:
        base = node.module
    return [base] + [f"{base}.{alias.name}" for alias in node.names if alias.name != "*"]


def _package_imports(files: dict, nodes, current: str | None = None,
                     current_is_package: bool = False) -> set[str]:
    """The package modules (names among ``files``' keys) the import statements ``nodes`` load."""
    return {name for node in nodes for target in _targets(node, current, current_is_package)
            for name in _with_parents(target) if name in files}


def module_closure(modules, package_dir=PACKAGE_DIR, files=None) -> set[str]:
    """``modules`` (dotted names of ``package_dir``'s package) and every package module they import,
    at module level or inside functions, transitively; with the packages' ``__init__`` modules.
    ``files``: :func:`module_files` of ``package_dir``, if the caller has it already."""
    files = module_files(package_dir) if files is None else files
    todo = {parent for name in modules for parent in _with_parents(name)}
    seen = set()
    while todo:
        name = todo.pop()
        if name in seen or name not in files:
            continue
        seen.add(name)
        path = files[name]
        stat = os.stat(path)
        todo |= _module_imports(name, str(path), stat.st_mtime_ns, stat.st_size, tuple(files))
    return seen


#: a package ``__init__`` with this line imports every module of its folder by name (the selector
#: kinds): importing the package counts as importing each of them
DISCOVERY_MARKER = re.compile(r"^DISCOVERS_ITS_MODULES = True$", re.MULTILINE)


@lru_cache(maxsize=None)
def _module_imports(name: str, path: str, mtime_ns: int, size: int, names: tuple) -> frozenset:
    """The package modules (among ``names``) that module ``name`` in ``path`` imports (a
    discovering package, :data:`DISCOVERY_MARKER`: also every module of its folder)."""
    found = _package_imports(dict.fromkeys(names), _statements(path, mtime_ns, size), name,
                             path.endswith("__init__.py"))
    if path.endswith("__init__.py") and DISCOVERY_MARKER.search(Path(path).read_text("utf-8")):
        found |= {other for other in names if other.rsplit(".", 1)[0] == name}
    return frozenset(found)


def _helper_imports(path: Path, names) -> tuple:
    """Import statements of script helper ``path`` that ``from helper import names`` may run:
    the module-level ones and those in the functions and classes named (``None``: all), and in
    what those refer to by name in the same file."""
    stat = os.stat(path)
    return _helper_statements(str(path), stat.st_mtime_ns, stat.st_size,
                              None if names is None else tuple(sorted(names)))


@lru_cache(maxsize=None)
def _helper_statements(path: str, mtime_ns: int, size: int, names) -> tuple:
    tree = ast.parse(Path(path).read_text(encoding="utf-8"))
    defs = {node.name: node for node in tree.body
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))}
    module_level = [node for node in tree.body if node not in defs.values()]
    nodes, todo = [], set(defs if names is None else names)
    for statement in module_level:
        for node in ast.walk(statement):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                nodes.append(node)
            elif isinstance(node, ast.Name):
                todo.add(node.id)
    seen = set()
    while todo:
        name = todo.pop()
        if name in seen or name not in defs:
            continue
        seen.add(name)
        for node in ast.walk(defs[name]):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                nodes.append(node)
            elif isinstance(node, ast.Name):
                todo.add(node.id)
    return tuple(nodes)


def script_closure(script, package_dir=PACKAGE_DIR, files=None) -> tuple[set[Path], set[str]]:
    """``(files, modules)`` a rule script depends on: the script and the helpers beside it that it
    imports from (``files``), and the package modules reached from them (``modules``,
    :func:`module_closure`)."""
    script = Path(script).resolve()
    package = module_files(package_dir) if files is None else files
    files, modules = {script}, set()
    todo = [(script, None)]  # (file, names imported from it; None: the whole file runs)
    seen = set()
    while todo:
        path, names = todo.pop()
        key = (path, None if names is None else frozenset(names))
        if key in seen:
            continue
        seen.add(key)
        nodes = import_statements(path) if path == script else _helper_imports(path, names)
        modules |= _package_imports(package, nodes)
        for node in nodes:
            if isinstance(node, ast.ImportFrom) and not node.level and node.module:
                helper = script.parent / f"{node.module}.py"
                if helper.is_file():
                    files.add(helper)
                    todo.append((helper, [alias.name for alias in node.names]))
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    helper = script.parent / f"{alias.name}.py"
                    if helper.is_file():
                        files.add(helper)
                        todo.append((helper, None))
    return files, module_closure(modules, package_dir, package)


def dependency_files(entry, package_dir=PACKAGE_DIR) -> list[Path]:
    """Every source file ``entry`` depends on, sorted: ``entry`` is a rule script (a path ending
    in ``.py``) or a package module (dotted name, e.g. ``safeinit.report.figures``)."""
    package = module_files(package_dir)
    if str(entry).endswith(".py"):
        files, modules = script_closure(entry, package_dir, package)
    else:
        files, modules = set(), module_closure([entry], package_dir, package)
    return sorted(files | {package[name] for name in modules})


def _label(path: Path, package_dir: Path) -> str:
    """A file's name in the hash: relative to the package's parent folder, or ``folder/name`` of
    a script, so that the hash does not depend on where the checkout lies."""
    try:
        return path.relative_to(package_dir.parent).as_posix()
    except ValueError:
        return f"{path.parent.name}/{path.name}"


def files_digest(files, package_dir=PACKAGE_DIR) -> str:
    """SHA-256 (hex) of ``files``' names (:func:`_label`) and contents, in the names' order."""
    package_dir = Path(package_dir)
    digest = hashlib.sha256()
    for label, path in sorted((_label(Path(p), package_dir), Path(p)) for p in files):
        digest.update(label.encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()


def code_hash(entry, package_dir=PACKAGE_DIR) -> str:
    """16-hex-digit content hash of every source file ``entry`` depends on (:func:`dependency_files`)."""
    return files_digest(dependency_files(entry, package_dir), package_dir)[:16]


def kernel_modules(package_dir=PACKAGE_DIR) -> list[str]:
    """The modules compiled numba code may come from: every package module that imports numba,
    and transitively what those import (constants and functions a kernel takes from another
    module are compiled into it)."""
    roots, files = [], module_files(package_dir)
    for name, path in files.items():
        if b"numba" not in path.read_bytes():
            continue  # (a quick look first: parsing every module's imports costs more)
        if any(target.split(".")[0] == "numba" for node in import_statements(path)
               if not getattr(node, "level", 0) for target in _targets(node, name, False)):
            roots.append(name)
    return sorted(module_closure(roots, package_dir, files))


def numba_cache_key(package_dir=PACKAGE_DIR) -> str:
    """16-hex-digit content hash of the :func:`kernel_modules`' sources."""
    files = module_files(package_dir)
    return files_digest([files[name] for name in kernel_modules(package_dir)], package_dir)[:16]


def numba_cache_dir(package_dir=PACKAGE_DIR, environ=os.environ) -> Path:
    """``<base>/numba-<numba_cache_key>``: the cache folder of this tree's kernels.

    ``base``: ``$SAFEINIT_NUMBA_CACHE_BASE`` where set (safeinit sets it to the user's
    ``NUMBA_CACHE_DIR`` or ``""``), else ``$NUMBA_CACHE_DIR`` (the user's choice); empty, the
    package's ``__pycache__`` (the user cache folder ``~/.cache/safeinit`` where the package folder
    is read-only).
    """
    package_dir = Path(package_dir)
    base = environ.get(NUMBA_CACHE_BASE_VARIABLE, environ.get("NUMBA_CACHE_DIR"))
    if not base:
        if os.access(package_dir, os.W_OK):
            base = package_dir / "__pycache__"
        else:
            base = Path(environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "safeinit"
    return Path(base) / f"numba-{numba_cache_key(package_dir)}"


def use_numba_cache_dir(package_dir=PACKAGE_DIR, environ=os.environ) -> Path:
    """Point numba's cache (``NUMBA_CACHE_DIR`` in ``environ``; for ``os.environ`` also
    ``numba.config.CACHE_DIR`` if numba is already imported) at :func:`numba_cache_dir`; to be called before any kernel module is
    imported (numba picks a cached function's folder when it is decorated). Returns the folder.

    The base folder is kept in ``$SAFEINIT_NUMBA_CACHE_BASE`` (set to ``""`` for the default), so
    a child process that imports safeinit (a Snakemake job, a test's subprocess) derives its own
    folder from its own sources under the user's base, not under its parent's folder.
    """
    if NUMBA_CACHE_BASE_VARIABLE not in environ:
        environ[NUMBA_CACHE_BASE_VARIABLE] = environ.get("NUMBA_CACHE_DIR", "")
    folder = numba_cache_dir(package_dir, environ)
    environ["NUMBA_CACHE_DIR"] = str(folder)
    if environ is os.environ and "numba" in sys.modules:  # numba read its environment already
        sys.modules["numba"].config.CACHE_DIR = str(folder)
    return folder
