"""The package's import graph has no circles: every ``hatraj`` import (module level, inside
a function or for type checking only) is an edge, and no module reaches itself."""

from __future__ import annotations

import ast
from pathlib import Path

from hatraj.core.imports import PACKAGE_DIR


def _module_of(path: Path) -> str:
    return ".".join(path.relative_to(PACKAGE_DIR.parent).with_suffix("").parts).removesuffix(
        ".__init__"
    )


def import_graph() -> dict[str, set[str]]:
    """``{module: the hatraj modules it imports}`` (``from a import b`` names ``a.b`` when
    that is a module, else ``a``; a package is its ``__init__``)."""
    modules = {_module_of(f): f for f in PACKAGE_DIR.rglob("*.py")}
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for me, f in modules.items():
        pkg = me if f.name == "__init__.py" else me.rpartition(".")[0]
        for node in ast.walk(ast.parse(f.read_text())):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                    base = ".".join([*up, base] if base else up)
                targets = [
                    f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                    for a in node.names
                ]
            for t in targets:
                while t and t not in modules:  # `import hatraj.a.b` -> the deepest module
                    t = t.rpartition(".")[0]
                if t and t != me and t.startswith("hatraj"):
                    graph[me].add(t)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_import_graph_has_no_circles():
    graph = import_graph()
    assert graph.get("hatraj.planner.planner")
    assert not cycles(graph), cycles(graph)


def test_a_circle_is_found():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_module_is_a_room_to_split():
    sizes = {
        str(f.relative_to(PACKAGE_DIR)): len(f.read_text().splitlines())
        for f in PACKAGE_DIR.rglob("*.py")
    }
    assert not {f: n for f, n in sizes.items() if n > 600}, "split these modules"
