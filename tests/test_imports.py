"""The import graph of src/icrcage has no cycles (issue 17).

Every module is parsed with :mod:`ast` (nothing is imported); each ``import icrcage...`` and
``from ... import ...`` of an icrcage module becomes an edge. An import at module level (including
inside ``if``/``try`` at the top) runs when the module is loaded; one inside a function or method
runs only when it is called. The test forbids cycles among module-level imports and among all
imports together, where only the function-level imports listed in ``KNOWN_LAZY_EDGES`` may close
a cycle (each must still exist and still close one, so the list cannot go stale). A cycle found
is reported with its path (``a -> b -> a``). Run this file as a script for the report.

``from pkg import name`` is an edge to ``pkg.name`` when that is a module, else to ``pkg`` (its
``__init__``). Edges to the parent packages that Python loads on the way are not counted: an
``__init__`` re-exporting its submodules would otherwise make every submodule's sibling import a
cycle.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = "icrcage"

# Function-level imports that close a cycle and are tolerated, as (importer, imported): none
# since every section is checked by its schema (icrcage.schemas), so config imports no stage.
# An edge added here must still exist, so the list cannot go stale; any other cycle fails the test.
KNOWN_LAZY_EDGES: set[tuple[str, str]] = set()


def _module_names(src: Path = SRC) -> dict[str, Path]:
    """Dotted module name -> file, for every module of the package (``__init__`` as the package)."""
    modules = {}
    for path in sorted((src / PACKAGE).rglob("*.py")):
        parts = list(path.relative_to(src).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        modules[".".join(parts)] = path
    return modules


def _is_package(name: str, modules: dict[str, Path]) -> bool:
    return modules[name].name == "__init__.py"


def _resolve_from(node: ast.ImportFrom, importer: str, modules: dict[str, Path]) -> str | None:
    """The absolute module a ``from X import ...`` names (relative levels resolved), or None."""
    if node.level == 0:
        return node.module
    base = importer.split(".")
    if not _is_package(importer, modules):
        base = base[:-1]
    if node.level > 1:
        base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _targets(node: ast.AST, importer: str, modules: dict[str, Path]) -> list[str]:
    """The icrcage modules an import statement loads (by name, not their parent packages)."""
    found = []
    if isinstance(node, ast.Import):
        for alias in node.names:
            name = alias.name
            while name and name not in modules:  # ``import icrcage.x.y`` of a non-module y
                name = name.rpartition(".")[0]
            if name.startswith(PACKAGE):
                found.append(name)
    elif isinstance(node, ast.ImportFrom):
        base = _resolve_from(node, importer, modules)
        if base is None or not (base == PACKAGE or base.startswith(PACKAGE + ".")):
            return found
        for alias in node.names:
            sub = f"{base}.{alias.name}"
            if sub in modules:
                found.append(sub)
            elif base in modules:
                found.append(base)
    return found


class _ImportVisitor(ast.NodeVisitor):
    """Collects (target, lazy) for every import; lazy = inside a function or method."""

    def __init__(self, importer: str, modules: dict[str, Path]):
        self.importer, self.modules = importer, modules
        self.depth = 0
        self.edges: list[tuple[str, bool]] = []

    def _function(self, node):
        self.depth += 1
        self.generic_visit(node)
        self.depth -= 1

    visit_FunctionDef = visit_AsyncFunctionDef = visit_Lambda = _function

    def _import(self, node):
        for target in _targets(node, self.importer, self.modules):
            if target != self.importer:
                self.edges.append((target, self.depth > 0))

    visit_Import = visit_ImportFrom = _import


def import_graph(src: Path = SRC) -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """(module-level graph, function-level graph): module -> the icrcage modules it imports."""
    modules = _module_names(src)
    eager = {name: set() for name in modules}
    lazy = {name: set() for name in modules}
    for name, path in modules.items():
        visitor = _ImportVisitor(name, modules)
        visitor.visit(ast.parse(path.read_text(), filename=str(path)))
        for target, is_lazy in visitor.edges:
            (lazy if is_lazy else eager)[name].add(target)
    return eager, lazy


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle path (first module repeated at the end) per strongly connected component.

    Tarjan's algorithm finds the components of more than one module; in each, a breadth-first
    search from its smallest module back to itself gives a shortest cycle to report.
    """
    index, low, on_stack, stack, components = {}, {}, set(), [], []
    counter = [0]

    def visit(node):
        index[node] = low[node] = counter[0]
        counter[0] += 1
        stack.append(node)
        on_stack.add(node)
        for succ in sorted(graph.get(node, ())):
            if succ not in index:
                visit(succ)
                low[node] = min(low[node], low[succ])
            elif succ in on_stack:
                low[node] = min(low[node], index[succ])
        if low[node] == index[node]:
            component = set()
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.add(member)
                if member == node:
                    break
            if len(component) > 1:
                components.append(component)

    for node in sorted(graph):
        if node not in index:
            visit(node)

    cycles = []
    for component in components:
        start = min(component)
        parent = {start: None}
        queue = [start]
        end = None
        while queue and end is None:
            node = queue.pop(0)
            for succ in sorted(graph[node] & component):
                if succ == start:
                    end = node
                    break
                if succ not in parent:
                    parent[succ] = node
                    queue.append(succ)
        path = []
        while end is not None:  # walk back from the last module before ``start``
            path.insert(0, end)
            end = parent[end]
        cycles.append(path + [start])
    return sorted(cycles)


def _describe(cycles: list[list[str]]) -> str:
    return "\n".join(" -> ".join(cycle) for cycle in cycles)


def test_graph_sees_the_package():
    """The walk finds the modules and both kinds of import (guards against a silent empty graph)."""
    eager, lazy = import_graph()
    assert "icrcage.icr.engine" in eager and "icrcage.config" in eager
    assert "icrcage.errors" in eager["icrcage.icr.engine"]  # ``from ..errors import UserError``
    assert "icrcage.icr._kernels" in lazy["icrcage.icr.engine"]  # imported inside functions
    assert "icrcage.icr.elements" in eager["icrcage.icr.engine"]  # ``from .elements import Elements``


def test_find_cycles_reports_the_path():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set(), "e": {"e2"}, "e2": {"e"}}
    assert find_cycles(graph) == [["a", "b", "c", "a"], ["e", "e2", "e"]]
    assert find_cycles({"a": {"b"}, "b": set()}) == []


def test_relative_imports_resolve(tmp_path):
    pkg = tmp_path / PACKAGE
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "top.py").write_text("from .sub import leaf\n")
    (pkg / "sub" / "__init__.py").write_text("from . import leaf\nfrom .leaf import VALUE\n")
    (pkg / "sub" / "leaf.py").write_text(
        "VALUE = 1\ndef f():\n    from ..top import g\n    import icrcage.sub\n")
    eager, lazy = import_graph(tmp_path)
    assert eager["icrcage.top"] == {"icrcage.sub.leaf"}
    assert eager["icrcage.sub"] == {"icrcage.sub.leaf"}
    assert lazy["icrcage.sub.leaf"] == {"icrcage.top", "icrcage.sub"}
    both = {name: eager[name] | lazy[name] for name in eager}
    assert find_cycles(eager) == []
    assert find_cycles(both) == [["icrcage.sub", "icrcage.sub.leaf", "icrcage.sub"]]


def test_no_module_level_import_cycles():
    eager, _ = import_graph()
    cycles = find_cycles(eager)
    assert not cycles, "module-level import cycles:\n" + _describe(cycles)


def test_no_import_cycles_even_through_function_level_imports():
    eager, lazy = import_graph()
    stale = {(a, b) for a, b in KNOWN_LAZY_EDGES if b not in lazy.get(a, ()) or b in eager[a]}
    assert not stale, f"KNOWN_LAZY_EDGES lists function-level imports that are gone: {sorted(stale)}"
    both = {name: eager[name] | {m for m in lazy[name] if (name, m) not in KNOWN_LAZY_EDGES}
            for name in eager}
    cycles = find_cycles(both)
    assert not cycles, "import cycles (counting function-level imports):\n" + _describe(cycles)


def test_known_lazy_edges_are_needed():
    """Each tolerated edge closes a cycle: dropping it from the list would fail the test above."""
    eager, lazy = import_graph()
    both = {name: eager[name] | lazy[name] for name in eager}
    for a, b in sorted(KNOWN_LAZY_EDGES):
        reached, todo = set(), [b]
        while todo:
            node = todo.pop()
            for succ in both[node]:
                if succ not in reached:
                    reached.add(succ)
                    todo.append(succ)
        assert a in reached, f"{a} -> {b} closes no cycle: remove it from KNOWN_LAZY_EDGES"


if __name__ == "__main__":  # pragma: no cover - a report for a person
    eager, lazy = import_graph()
    print("module-level:\n" + (_describe(find_cycles(eager)) or "none"))
    print("with function-level (none tolerated):\n" + (_describe(find_cycles(
        {n: eager[n] | lazy[n] for n in eager})) or "none"))
    pytest.main([__file__, "-q"])
