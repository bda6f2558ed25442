"""The package's import graph, read from the source (no import executed): which project modules
each module imports at its top and inside functions, imports of other modules' private names, and
the strongly connected components (import circles) of the graph with the function-local imports
counted (an import inside a function is still an arrow). Imports under ``if TYPE_CHECKING:`` are
annotations only and left out. Used by tests/test_layering.py and benchmarks/bench_layering.py.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass, field
from pathlib import Path

import networkx as nx

PACKAGE = Path(__file__).resolve().parents[1] / "haptic_pin"


@dataclass
class ImportGraph:
    modules: dict[str, Path]
    top: dict[str, set[str]] = field(default_factory=dict)
    """Module -> project modules it imports at its top level."""
    local: list[tuple[str, str, int]] = field(default_factory=list)
    """(module, imported module, line) of every function-local project import."""
    private: list[tuple[str, str, str]] = field(default_factory=list)
    """(module, imported module, name) of every import of another module's private name."""

    def graph(self, with_local: bool = True) -> nx.DiGraph:
        g = nx.DiGraph()
        g.add_nodes_from(self.modules)
        for m, targets in self.top.items():
            g.add_edges_from((m, t) for t in targets)
        if with_local:
            g.add_edges_from((m, t) for m, t, _ in self.local)
        # a package's __init__ importing its own submodules is a re-export, not an arrow
        g.remove_edges_from([(a, b) for a, b in list(g.edges) if b.startswith(a + ".")])
        return g

    def circles(self, with_local: bool = True) -> list[list[str]]:
        return sorted(sorted(c) for c in nx.strongly_connected_components(self.graph(with_local)) if len(c) > 1)


def _type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def read_graph(package: Path = PACKAGE) -> ImportGraph:
    modules = {}
    for path in sorted(package.rglob("*.py")):
        parts = path.relative_to(package.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        modules[name] = path
    out = ImportGraph(modules, {m: set() for m in modules})
    for name, path in modules.items():
        tree = ast.parse(path.read_text())
        package_name = name if path.name == "__init__.py" else name.rpartition(".")[0]
        skip = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If) and _type_checking(node)
                for n in ast.walk(node)}
        # an import runs at the module's import unless it sits in a function (a module-level
        # ``try:`` around an optional extension, a class body: top level)
        in_function = {id(n) for node in ast.walk(tree) if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
                       for n in ast.walk(node)}
        for node in ast.walk(tree):
            if not isinstance(node, (ast.Import, ast.ImportFrom)) or id(node) in skip:
                continue
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package_name.split(".")
                    base = base[: len(base) - node.level + 1]
                    source = ".".join(base + ([node.module] if node.module else []))
                else:
                    source = node.module or ""
                targets = [f"{source}.{a.name}" if f"{source}.{a.name}" in modules else source for a in node.names]
                for a in node.names:
                    if a.name.startswith("_") and not a.name.startswith("__") and a.name != "_kernel":
                        if source in modules and source != name:
                            out.private.append((name, source, a.name))
            else:
                targets = [a.name for a in node.names]
            for target in {t for t in targets if t in modules and t != name}:
                if id(node) not in in_function:
                    out.top[name].add(target)
                else:
                    out.local.append((name, target, node.lineno))
    return out
