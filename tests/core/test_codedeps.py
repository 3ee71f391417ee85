"""Code dependencies from the import graph (safeinit.core.codedeps): closures, hashes, numba cache folder.

Fake packages in temporary folders check the graph walk (relative, absolute and function-level
imports, subpackages, script helpers); the real package and scripts check what the rules get.
"""

import ast
import os
import re
from pathlib import Path

import pytest

from safeinit.core import codedeps

REPO = Path(__file__).resolve().parents[2]
PACKAGE = REPO / "src" / "safeinit"
SCRIPTS = REPO / "workflow" / "scripts"


def write(root, files):
    for name, text in files.items():
        path = Path(root) / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


@pytest.fixture
def fake(tmp_path):
    """A package ``pkg`` with every import form, and a scripts folder with a helper."""
    write(tmp_path, {
        "pkg/__init__.py": "from ._init_dep import X\n",
        "pkg/_init_dep.py": "X = 1\n",
        "pkg/a.py": ("import os\nfrom . import b\n\n\ndef f():\n    from .c import g  # lazy\n"
                     "    return g\n"),
        "pkg/b.py": "import numpy as np\nimport pkg.d\nfrom pkg import e\n",
        "pkg/c.py": "from .sub.s1 import h\n",
        "pkg/d.py": "from .leaf import (\n    LEAF,\n)\n",
        "pkg/e.py": "",
        "pkg/leaf.py": "LEAF = 1\n",
        "pkg/sub/__init__.py": "",
        "pkg/sub/s1.py": "from .. import leaf2\nfrom ..sub import s2\n",
        "pkg/sub/s2.py": "",
        "pkg/leaf2.py": "",
        "pkg/unrelated.py": "from . import leaf\n",
        "scripts/_helper.py": ("import sys\nfrom pkg.e import *\n\n\ndef light():\n    return _inner()\n\n\n"
                               "def _inner():\n    from pkg.leaf import LEAF\n    return LEAF\n\n\n"
                               "def heavy():\n    from pkg.unrelated import leaf\n    return leaf\n"),
        "scripts/light.py": "from _helper import light\nfrom pkg.a import f\n",
        "scripts/heavy.py": "from _helper import heavy\n",
        "scripts/nothing.py": "import json\n",
    })
    return tmp_path


def names(modules):
    return sorted(modules)


def test_closure_follows_relative_absolute_function_level_and_package_imports(fake):
    pkg = fake / "pkg"
    assert names(codedeps.module_closure(["pkg.a"], pkg)) == [
        "pkg", "pkg._init_dep", "pkg.a", "pkg.b", "pkg.c", "pkg.d", "pkg.e", "pkg.leaf",
        "pkg.leaf2", "pkg.sub", "pkg.sub.s1", "pkg.sub.s2"]
    # what nothing imports is not reached; the package's __init__ always is
    assert names(codedeps.module_closure(["pkg.leaf"], pkg)) == ["pkg", "pkg._init_dep", "pkg.leaf"]
    assert "pkg.unrelated" not in codedeps.module_closure(["pkg.a"], pkg)


def test_a_script_depends_on_the_helper_functions_it_imports_not_on_the_whole_helper(fake):
    pkg = fake / "pkg"
    files, modules = codedeps.script_closure(fake / "scripts" / "light.py", pkg)
    assert sorted(p.name for p in files) == ["_helper.py", "light.py"]
    assert "pkg.leaf" in modules and "pkg.e" in modules  # light -> _inner; the helper's star import
    assert "pkg.unrelated" not in modules  # only heavy() imports it
    _, modules = codedeps.script_closure(fake / "scripts" / "heavy.py", pkg)
    assert "pkg.unrelated" in modules and "pkg.a" not in modules
    files, modules = codedeps.script_closure(fake / "scripts" / "nothing.py", pkg)
    assert [p.name for p in files] == ["nothing.py"] and modules == set()


def test_hash_follows_edits_of_reached_files_only_and_ignores_touches(fake):
    pkg, script = fake / "pkg", fake / "scripts" / "light.py"
    before = codedeps.code_hash(script, pkg)
    assert re.fullmatch(r"[0-9a-f]{16}", before)
    unrelated = pkg / "unrelated.py"
    unrelated.write_text(unrelated.read_text() + "# edit\n")
    assert codedeps.code_hash(script, pkg) == before
    leaf2 = pkg / "leaf2.py"  # reached through a -> c -> sub.s1, two packages deep
    os.utime(leaf2, (1, 1))
    assert codedeps.code_hash(script, pkg) == before  # a touch is no edit
    leaf2.write_text("# edit\n")
    after = codedeps.code_hash(script, pkg)
    assert after != before
    helper = fake / "scripts" / "_helper.py"
    helper.write_text(helper.read_text() + "# edit\n")
    assert codedeps.code_hash(script, pkg) != after  # the helper's own source counts
    assert codedeps.code_hash("pkg.leaf2", pkg) != codedeps.code_hash("pkg.leaf", pkg)


def test_hash_does_not_depend_on_where_the_checkout_lies(fake, tmp_path_factory):
    import shutil

    other = tmp_path_factory.mktemp("elsewhere") / "copy"
    shutil.copytree(fake, other)
    assert (codedeps.code_hash(other / "scripts" / "light.py", other / "pkg")
            == codedeps.code_hash(fake / "scripts" / "light.py", fake / "pkg"))


def test_a_new_module_is_reached_as_soon_as_something_imports_it(fake):
    pkg, script = fake / "pkg", fake / "scripts" / "light.py"
    before = codedeps.code_hash(script, pkg)
    write(fake, {"pkg/new.py": "", "pkg/leaf.py": "from .new import *\nLEAF = 1\n"})
    assert "pkg.new" in codedeps.script_closure(script, pkg)[1]
    assert codedeps.code_hash(script, pkg) != before


def test_numba_key_covers_kernel_modules_and_their_callees_derived_from_imports(fake):
    pkg = fake / "pkg"
    write(fake, {
        "pkg/kernel.py": "from numba import njit\nfrom .callee import step\n",
        "pkg/callee.py": "from . import leaf\n\n\ndef step():\n    return 0\n",
    })
    assert codedeps.kernel_modules(pkg) == ["pkg", "pkg._init_dep", "pkg.callee", "pkg.kernel",
                                            "pkg.leaf"]
    key = codedeps.numba_cache_key(pkg)
    (pkg / "unrelated.py").write_text("# edit\n")
    assert codedeps.numba_cache_key(pkg) == key
    (pkg / "callee.py").write_text((pkg / "callee.py").read_text() + "# edit\n")
    edited = codedeps.numba_cache_key(pkg)
    assert edited != key
    # a new kernel module (another developer's) is covered without any list to edit
    write(fake, {"pkg/pair_system.py": "import numba\nfrom .e import *\n"})
    assert {"pkg.pair_system", "pkg.e"} <= set(codedeps.kernel_modules(pkg))
    assert codedeps.numba_cache_key(pkg) != edited


def test_numba_cache_dir_keeps_the_users_base_in_children_and_in_numba(fake):
    import numba

    pkg = fake / "pkg"
    ours = numba.config.CACHE_DIR
    write(fake, {"pkg/kernel.py": "import numba\n"})
    key = codedeps.numba_cache_key(pkg)
    assert codedeps.numba_cache_dir(pkg, {}) == pkg / "__pycache__" / f"numba-{key}"
    assert codedeps.numba_cache_dir(pkg, {"NUMBA_CACHE_DIR": "/u"}) == Path("/u") / f"numba-{key}"
    environ = {"NUMBA_CACHE_DIR": "/u"}
    folder = codedeps.use_numba_cache_dir(pkg, environ)
    assert environ == {"NUMBA_CACHE_DIR": str(folder), "SAFEINIT_NUMBA_CACHE_BASE": "/u"}
    # a child inherits both: it derives its folder from its own sources under the user's base
    (pkg / "kernel.py").write_text("import numba\n# edit\n")
    child = codedeps.use_numba_cache_dir(pkg, dict(environ))
    assert child.parent == Path("/u") and child != folder
    environ = {}  # no user's choice: the package's __pycache__, in the child too
    folder = codedeps.use_numba_cache_dir(pkg, environ)
    assert environ["SAFEINIT_NUMBA_CACHE_BASE"] == "" and folder.parent == pkg / "__pycache__"
    assert codedeps.use_numba_cache_dir(pkg, dict(environ)).parent == pkg / "__pycache__"
    assert numba.config.CACHE_DIR == ours  # another environment is not this process's numba
    assert numba.config.CACHE_DIR == os.environ["NUMBA_CACHE_DIR"]  # this process: set at import
    assert Path(numba.config.CACHE_DIR) == codedeps.numba_cache_dir(PACKAGE)


def _full_walk(path):
    return [ast.dump(node) for node in ast.walk(ast.parse(path.read_text()))
            if isinstance(node, (ast.Import, ast.ImportFrom))]


@pytest.mark.parametrize("path", sorted(PACKAGE.rglob("*.py")) + sorted(SCRIPTS.glob("*.py")),
                         ids=lambda p: p.name)
def test_statement_scan_finds_exactly_the_imports_of_a_full_parse(path):
    assert sorted(ast.dump(n) for n in codedeps.import_statements(path)) == sorted(_full_walk(path))


def test_rules_get_their_own_scripts_closure():
    """Every rule with a script has ``code=script_code("<its script>")`` (but the store's creation:
    an existing store is never created again); the closures are the imports (a value grid needs
    no simulator, a table no model, the selectors the interaction features)."""
    for smk in sorted((REPO / "workflow" / "rules").glob("*.smk")):
        text = smk.read_text()
        for block in re.split(r"\n(?=rule |for _|    rule:)", text)[1:]:
            script = re.search(r'script:\s*"\.\./scripts/(\w+\.py)"', block)
            if block.startswith("rule mlflow_store:"):
                assert "code=" not in block
            elif script:
                assert f'code=script_code("{script.group(1)}")' in block, (smk.name, block[:80])
            else:
                assert "code=" not in block
    assert "code_hash(" not in (REPO / "workflow" / "rules" / "common.smk").read_text().replace(
        "return code_hash(SCRIPTS / script, PKG)", "")

    def modules(script):
        return {m.removeprefix("safeinit.") for m in codedeps.script_closure(SCRIPTS / script)[1]}

    assert {"reach.hj_solver", "reach.value_grid"} <= modules("value_grid.py")
    assert not modules("value_grid.py") & {"sim.simulator", "sim.controller", "models", "datasets.run_shards"}
    assert not modules("tables.py") & {"sim.simulator", "models", "reach.hj_solver"}
    assert {"sim.simulator", "sim.controller", "sim.assignment", "reach.dynamics", "sim.scenarios", "datasets.run_shards"} <= \
        modules("data_shard.py")
    assert {"evaluation.cells", "models", "sim.simulator", "features.paper_map"} <= modules("evaluate_cells.py")
    assert {"features.interaction", "selection.selectors", "evaluation.selector_tables"} <= modules("score_selectors.py")
    assert "reach.hj_solver" not in modules("evaluate_cells.py")
