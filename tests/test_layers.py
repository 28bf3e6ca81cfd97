"""The package's layers, enforced: errors <- model <- numerics <- pipeline <- analysis <- studies <- cli.

A module may import its own layer and the layers below it, never one above (each subpackage's
docstring says what it holds and may import).  Every module is parsed with ``ast``; imports at
module level, inside functions and under ``if TYPE_CHECKING``, absolute and relative, and
``importlib.import_module("...")`` with a literal name all count.  ``from musclepipe import X``
counts as an import of the module that defines X (the lazy table in ``musclepipe/__init__.py``).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "musclepipe"
LAYERS = ("errors", "model", "numerics", "pipeline", "analysis", "studies", "cli")


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def root_exports() -> dict[str, str]:
    """``musclepipe/__init__.py``'s ``_EXPORTS``: public name -> module that defines it."""
    tree = ast.parse((PACKAGE / "__init__.py").read_text())
    for node in tree.body:
        if isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            if any(isinstance(t, ast.Name) and t.id == "_EXPORTS" for t in targets):
                return ast.literal_eval(node.value)
    return {}


def layer_of(module: str) -> int | None:
    """Index in LAYERS of a musclepipe module; None for the root package and for other packages."""
    parts = module.split(".")
    if parts[0] != "musclepipe" or len(parts) == 1:
        return None
    return LAYERS.index(parts[1]) if parts[1] in LAYERS else None


def from_target(node: ast.ImportFrom, package: str) -> str:
    """The module a ``from ... import`` names, a relative one resolved against ``package``."""
    if not node.level:
        return node.module
    base = package.split(".")[: len(package.split(".")) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def imported_modules(source: str, module: str, is_package: bool, exports: dict[str, str]):
    """(line, imported module) for every import in ``source``, relative ones resolved."""
    package = module if is_package else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            target = from_target(node, package)
            for alias in node.names:
                if target == "musclepipe" and alias.name in exports:
                    yield node.lineno, exports[alias.name]
                elif target == "musclepipe" or node.module is None:
                    yield node.lineno, f"{target}.{alias.name}"  # a submodule, or a name of the package
                else:
                    yield node.lineno, target
        elif (isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", None)) == "import_module"
              and node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
            yield node.lineno, node.args[0].value


def violations(source: str, module: str, is_package: bool = False, exports: dict[str, str] | None = None) -> list[str]:
    """Imports in ``source`` (the text of ``module``) that run from a lower layer to a higher one."""
    own = layer_of(module)
    if own is None:  # the root package: a facade over every layer
        return []
    out = []
    for line, target in imported_modules(source, module, is_package, exports or {}):
        theirs = layer_of(target)
        if theirs is not None and theirs > own:
            out.append(f"{module}:{line} imports {target} ({LAYERS[own]} must not import {LAYERS[theirs]})")
    return out


MODULES = sorted(PACKAGE.rglob("*.py"))


def test_every_layer_is_a_package_with_a_docstring_that_states_its_imports():
    for i, layer in enumerate(LAYERS[1:], start=1):
        doc = ast.get_docstring(ast.parse((PACKAGE / layer / "__init__.py").read_text())) or ""
        assert "May import" in doc, f"musclepipe/{layer}/__init__.py must say what it may import"
        for higher in LAYERS[i + 1:]:
            assert f"musclepipe.{higher}" not in doc.split("May import", 1)[1].split("\n\n")[0], (layer, higher)
    assert {p.relative_to(PACKAGE).parts[0] for p in MODULES if p.parent != PACKAGE} <= set(LAYERS)  # subpackages sit in a layer


@pytest.mark.parametrize("path", MODULES, ids=lambda p: module_name(p))
def test_no_import_runs_up_the_layers(path):
    assert violations(path.read_text(), module_name(path), path.name == "__init__.py", root_exports()) == []


@pytest.mark.parametrize("source,module,is_package,expected", [
    ("import musclepipe.analysis.report", "musclepipe.pipeline.store", False, "musclepipe.analysis.report"),
    ("def f():\n    from musclepipe.cli.main import app\n", "musclepipe.analysis.tables", False, "musclepipe.cli.main"),
    ("from ..analysis import points", "musclepipe.numerics.solve", False, "musclepipe.analysis"),
    ("from .. import pipeline", "musclepipe.model.thesis", False, "musclepipe.pipeline"),
    ("from ..pipeline.io import write_parquet", "musclepipe.model", True, "musclepipe.pipeline.io"),
    ("from musclepipe import simulate", "musclepipe.model.catalogue", False, "musclepipe.numerics.solve"),
    ("from musclepipe import numerics", "musclepipe.errors", False, "musclepipe.numerics"),
    ("if TYPE_CHECKING:\n    import musclepipe.numerics.lanes\n", "musclepipe.model.relations", False, "musclepipe.numerics.lanes"),
    ("import importlib\nimportlib.import_module('musclepipe.cli')", "musclepipe.pipeline.execute", False, "musclepipe.cli"),
])
def test_checker_catches_a_planted_upward_import(source, module, is_package, expected):
    found = violations(source, module, is_package, root_exports())
    assert len(found) == 1 and f"imports {expected} " in found[0], found


@pytest.mark.parametrize("source,module", [
    ("from musclepipe.model.catalogue import MODELS\nimport numpy", "musclepipe.numerics.solve"),
    ("from . import points\nfrom ..numerics import solve", "musclepipe.analysis.tables"),
    ("from musclepipe import InputError, __version__", "musclepipe.pipeline.provenance"),
    ("def f():\n    from musclepipe.analysis.report import write_report\n", "musclepipe.cli.main"),
])
def test_checker_accepts_imports_down_the_layers(source, module):
    assert violations(source, module, False, root_exports()) == []


@pytest.mark.parametrize("path", MODULES, ids=lambda p: module_name(p))
def test_no_module_is_over_400_lines(path):
    """Small modules, named for what they hold: a longer one must say why in its docstring."""
    n = len(path.read_text().splitlines())
    doc = ast.get_docstring(ast.parse(path.read_text())) or ""
    assert n <= 400 or "longer than 400 lines because" in doc, f"{module_name(path)}: {n} lines"


# ----------------------------------------------------------------------------- no cycle inside a layer


def module_graph(paths, root: Path = PACKAGE.parent) -> dict[str, set[str]]:
    """module -> the modules of ``paths`` it imports, at module level or inside a function.
    ``from pkg import name`` counts as an import of ``pkg.name`` where that is a module (Python
    runs ``pkg/__init__`` first, but that is the package's doing, not a dependency of the
    importer on its siblings)."""
    def name_of(path: Path) -> str:
        parts = path.relative_to(root).with_suffix("").parts
        return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)

    names = {name_of(p) for p in paths}
    graph: dict[str, set[str]] = {}
    for p in paths:
        me, is_pkg = name_of(p), p.name == "__init__.py"
        package = me if is_pkg else me.rpartition(".")[0]
        out: set[str] = set()
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.Import):
                out.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                target = from_target(node, package)
                for a in node.names:
                    out.add(f"{target}.{a.name}" if f"{target}.{a.name}" in names else target)
        graph[me] = {t for t in out if t in names} - {me}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """A cycle of ``graph`` as a path that ends where it starts, or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node):
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


@pytest.mark.parametrize("layer", LAYERS[1:])
def test_no_import_cycle_inside_a_layer(layer):
    """Within each layer the modules import one way too, function-level imports included (a
    function-level import that closes a cycle only hides it from Python's start-up)."""
    graph = module_graph(sorted((PACKAGE / layer).rglob("*.py")))
    assert find_cycle(graph) is None, " -> ".join(find_cycle(graph))


def test_the_cycle_finder_sees_a_planted_function_level_cycle(tmp_path):
    pkg = tmp_path / "musclepipe" / "pipeline"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from musclepipe.pipeline.b import x\n")
    (pkg / "b.py").write_text("def f():\n    from musclepipe.pipeline import a\n")
    (pkg / "c.py").write_text("from musclepipe.pipeline import b\n")
    graph = module_graph(sorted(pkg.glob("*.py")), root=tmp_path)
    assert graph["musclepipe.pipeline.c"] == {"musclepipe.pipeline.b"}  # the submodule, not the package
    assert find_cycle(graph) == ["musclepipe.pipeline.a", "musclepipe.pipeline.b", "musclepipe.pipeline.a"]
    (pkg / "b.py").write_text("def f():\n    pass\n")
    assert find_cycle(module_graph(sorted(pkg.glob("*.py")), root=tmp_path)) is None
