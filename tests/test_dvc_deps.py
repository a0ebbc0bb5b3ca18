"""dvc.yaml's code deps are exactly what each stage imports (no stale stage can hide)."""

from pathlib import Path

import yaml

from hatraj._imports import PACKAGE_DIR, module_closure

ROOT = Path(__file__).resolve().parents[1]


def _stages():
    spec = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    for name, st in spec.items():
        body = st.get("do", st)
        yield (
            name,
            body["cmd"],
            [next(iter(d)) if isinstance(d, dict) else d for d in body["deps"]],
        )


def test_every_stage_lists_the_package_modules_its_entry_point_imports():
    for name, cmd, deps in _stages():
        script = ROOT / cmd.split()[1]
        want = {str(p.relative_to(ROOT)) for p in module_closure(script)}
        have = {d for d in deps if d.startswith("src/")}
        assert str(script.relative_to(ROOT)) in deps, name
        assert want == have, (name, sorted(want - have), sorted(have - want))


def test_closure_follows_indirect_imports():
    gen = {p.name for p in module_closure("hatraj.generate")}
    assert {"generate.py", "collision.py", "mesh_check.py", "config.py", "_array.py"} <= gen
    assert "planner.py" not in gen
    assert all(
        p.parent == PACKAGE_DIR or PACKAGE_DIR in p.parents
        for p in module_closure("hatraj.planner")
    )
