"""The benchmark scripts' shared harness: tables, reports, params with overrides; every
script takes its machine line from it."""

from __future__ import annotations

import json

import pytest

from hatraj.core.config import ConfigError
from tests.conftest import ROOT, load_benchmark


def test_tables_reports_and_params(tmp_path):
    h = load_benchmark("harness")
    assert h.md_table(["family", "n"], [["a", 1], ["b", 22]]) == [
        "| family | n |",
        "|---|---:|",
        "| a | 1 |",
        "| b | 22 |",
    ]
    h.write_report(tmp_path / "r", ["# t", "x"], {"rows": [1]})
    assert (tmp_path / "r.md").read_text() == "# t\nx\n"
    assert json.loads((tmp_path / "r.json").read_text()) == {"rows": [1]}
    assert h.params_with(ROOT / "params.yaml", ["planner.threads=1"]).planner.threads == 1
    with pytest.raises(ConfigError, match=r"planner\.nope"):
        h.params_with(ROOT / "params.yaml", ["planner.nope=1"])
    assert "cores" in h.machine_specs()


def test_every_benchmark_script_uses_the_harness_machine_line():
    for f in sorted((ROOT / "benchmarks").glob("*.py")):
        text = f.read_text()
        assert "platform.machine()" not in text or f.name == "harness.py", f.name


def test_family_scenes_are_drawn_once_and_kept(params, collision, tmp_path, monkeypatch):
    """A family's draw is kept: a second call (and a shorter one of the same seed) reads it
    back instead of drawing again."""
    from hatraj.core.config import check_params
    from hatraj.data.scene import scene_to_dict

    h = load_benchmark("harness")
    monkeypatch.setattr(h, "SCENE_CACHE", tmp_path)
    typed = check_params(params)
    first = h.family_scenes(collision, typed, "nominal", 2, 31)
    assert (tmp_path / "nominal-31-2.jsonl").is_file()

    def no_draw(*a, **k):
        raise AssertionError("drawn again")

    monkeypatch.setattr(h, "draw_family", no_draw)
    again = h.family_scenes(collision, typed, "nominal", 2, 31)
    shorter = h.family_scenes(collision, typed, "nominal", 1, 31)
    as_dicts = [json.dumps(scene_to_dict(s)) for s in first]
    assert [json.dumps(scene_to_dict(s)) for s in again] == as_dicts
    assert [json.dumps(scene_to_dict(s)) for s in shorter] == as_dicts[:1]
