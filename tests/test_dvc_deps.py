"""dvc.yaml's code deps cover what each stage imports (no stale stage can hide), and the
package's layers import only downward."""

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from hatraj.core.imports import PACKAGE_DIR, module_closure

ROOT = Path(__file__).resolve().parents[1]
# bottom to top; a module may import its own layer and those below it
LAYERS = (
    "core",
    "robot",
    "data",
    "learning",
    "sampling",
    "execution",
    "planner",
    "evaluation",
    "tracking",
)


def _stages():
    spec = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    for name, st in spec.items():
        body = st.get("do", st)
        deps = [next(iter(d)) if isinstance(d, dict) else d for d in body["deps"]]
        yield name, body["cmd"], deps, st.get("foreach")


def _covered(path: Path, deps: list[str]) -> bool:
    rel = path.relative_to(ROOT)
    return any(rel == Path(d) or Path(d) in rel.parents for d in deps)


def test_every_stage_depends_on_every_package_module_its_entry_point_imports():
    for name, cmd, deps, _ in _stages():
        script = ROOT / cmd.split()[1]
        assert str(script.relative_to(ROOT)) in deps, name
        missing = [str(p) for p in module_closure(script) if not _covered(p, deps)]
        assert not missing, (name, missing)
        for d in deps:
            if d.startswith("src/"):
                assert (ROOT / d).exists(), (name, d)


def test_closure_follows_indirect_imports():
    gen = {str(p.relative_to(PACKAGE_DIR)) for p in module_closure("hatraj.data.generate")}
    assert {
        "data/generate.py",
        "robot/collision.py",
        "robot/mesh_check.py",
        "core/config.py",
        "core/arrays.py",
        "__init__.py",
        "robot/__init__.py",
    } <= gen
    assert not any(p.startswith(("planner/", "learning/", "sampling/")) for p in gen)
    assert all(PACKAGE_DIR in p.parents for p in module_closure("hatraj.planner.planner"))


def _layer(module: str) -> int | None:
    parts = module.split(".")
    if parts[0] != "hatraj" or len(parts) < 2:
        return None
    return LAYERS.index(parts[1]) if parts[1] in LAYERS else len(LAYERS)  # cli: the top


def test_imports_only_run_downward():
    """Every ``hatraj`` import (module level or inside a function) of a module in layer L
    names layer L or one below it; the layer of each subpackage is its place in LAYERS."""
    assert sorted(p.name for p in PACKAGE_DIR.iterdir() if (p / "__init__.py").is_file()) == (
        sorted(LAYERS)
    )
    upward = []
    for f in sorted(PACKAGE_DIR.rglob("*.py")):
        me = ".".join(f.relative_to(PACKAGE_DIR.parent).with_suffix("").parts)
        mine = _layer(me.removesuffix(".__init__"))
        if mine is None:
            continue
        for node in ast.walk(ast.parse(f.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            upward += [(me, n) for n in names if (_layer(n) or 0) > mine]
    assert not upward, upward


def _code_only_pipeline(dst: Path) -> dict[str, list[str]]:
    """dvc.yaml with each stage's real code deps and a no-op command (no outs, params or
    data deps), so that ``dvc status`` reports code changes only."""
    spec = yaml.safe_load((ROOT / "dvc.yaml").read_text())
    stages, expanded = {}, {}
    for name, cmd, deps, foreach in _stages():
        code = [d for d in deps if d.startswith(("src/", "pipeline/"))]
        body = {"cmd": "true", "deps": code}
        stages[name] = {"foreach": foreach, "do": body} if foreach else body
        for item in foreach or [None]:
            expanded[f"{name}@{item}" if item else name] = [cmd.split()[1], *code]
    assert set(stages) == set(spec["stages"])
    (dst / "dvc.yaml").write_text(yaml.safe_dump({"stages": stages}))
    return expanded


def _changed(cwd: Path) -> set[str]:
    out = subprocess.run(
        [sys.executable, "-m", "dvc", "status", "--json"],
        cwd=cwd,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    return {stage for stage, changes in yaml.safe_load(out or "{}").items() if changes}


@pytest.mark.slow
def test_touching_a_module_marks_every_stage_that_imports_it(tmp_path):
    """Real DVC on a copy: after one ``dvc repro`` of the code-only pipeline, editing any of
    a sample of modules (one per layer, the package ``__init__``, a tracking module) makes
    ``dvc status`` report exactly the stages whose code deps hold it, a superset of those
    whose entry point imports it."""
    shutil.copytree(ROOT / "src", tmp_path / "src", ignore=shutil.ignore_patterns("*.pyc"))
    shutil.copytree(ROOT / "pipeline", tmp_path / "pipeline")
    shutil.copy(ROOT / ".dvcignore", tmp_path / ".dvcignore")
    stages = _code_only_pipeline(tmp_path)
    dvc = [sys.executable, "-m", "dvc"]
    subprocess.run([*dvc, "init", "--no-scm", "-q"], cwd=tmp_path, check=True)
    subprocess.run([*dvc, "repro", "-q"], cwd=tmp_path, check=True, capture_output=True)
    assert _changed(tmp_path) == set()
    sample = [
        "__init__.py",
        "core/arrays.py",
        "robot/geometry.py",
        "data/scene.py",
        "learning/losses.py",
        "sampling/steps.py",
        "planner/selection.py",
        "evaluation/report.py",
        "tracking/pyfunc.py",
    ]
    for rel in sample:
        f = tmp_path / "src/hatraj" / rel
        original = f.read_text()
        f.write_text(original + "\n# touched\n")
        importing = {
            s
            for s, deps in stages.items()
            if ROOT / "src/hatraj" / rel in module_closure(ROOT / deps[0])
        }
        holding = {
            s for s, deps in stages.items() if _covered(ROOT / "src/hatraj" / rel, deps[1:])
        }
        changed = _changed(tmp_path)
        assert importing <= changed == holding, (rel, importing, changed, holding)
        f.write_text(original)
        # a __pycache__ next to the sources is not a code change
        (f.parent / "__pycache__").mkdir(exist_ok=True)
        (f.parent / "__pycache__" / "x.cpython-311.pyc").write_bytes(b"\0")
        assert _changed(tmp_path) == set(), rel
