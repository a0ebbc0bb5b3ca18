"""What a module depends on inside the package: the one source of truth for code deps.

``dvc.yaml`` lists, for each stage, the layer directories (and package files) that hold
every module its entry point imports directly or not (a test checks that they cover
:func:`module_closure`, and that ``dvc status`` then marks the stage changed when any of
those modules changes), and ``generate`` hashes the same closure into its shard key, so no
list of files is kept by hand.
"""

from __future__ import annotations

import ast
from pathlib import Path

__all__ = ["PACKAGE_DIR", "module_closure"]

PACKAGE_DIR = Path(__file__).resolve().parents[1]


def _module_file(name: str) -> Path | None:
    parts = name.split(".")
    if parts[0] != "hatraj":
        return None
    base = PACKAGE_DIR.joinpath(*parts[1:])
    for cand in (base.with_suffix(".py"), base / "__init__.py"):
        if cand.is_file():
            return cand
    return None


def _imports(path: Path) -> set[str]:
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out.update(f"{node.module}.{a.name}" for a in node.names)
    return out


def module_closure(entry: str | Path) -> list[Path]:
    """Package files that ``entry`` (a module name such as ``hatraj.data.generate`` or a script
    path) imports, directly or through other package modules, itself included when it is a
    package module; sorted. Imports inside functions count too (they run when called)."""
    is_name = isinstance(entry, str) and not entry.endswith(".py")
    start = _module_file(entry) if is_name else Path(entry).resolve()
    if start is None or not start.is_file():
        raise FileNotFoundError(f"{entry}: no such module or file")
    seen: set[Path] = set()
    todo = [start]
    while todo:
        f = todo.pop()
        if f in seen:
            continue
        seen.add(f)
        for pkg in f.parents:  # importing a module runs every enclosing package's __init__
            if pkg == PACKAGE_DIR.parent:
                break
            init = pkg / "__init__.py"
            if init.is_file() and init not in seen and PACKAGE_DIR in (pkg, *pkg.parents):
                todo.append(init)
        for name in _imports(f):
            g = _module_file(name)
            if g is not None and g not in seen:
                todo.append(g)
            parent = name.rsplit(".", 1)[0]
            init = _module_file(parent) if "." in name else None
            if init is not None and init.name == "__init__.py" and init not in seen:
                todo.append(init)
    return sorted(p for p in seen if PACKAGE_DIR in p.parents or p.parent == PACKAGE_DIR)
