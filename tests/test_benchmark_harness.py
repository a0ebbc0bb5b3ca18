"""The benchmark scripts' shared harness: tables, reports, params with overrides, cached
scenes; every script imports (its harness names resolve)."""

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


def test_cached_scenes_are_drawn_once(tmp_path, collision, scene_cfg):
    from hatraj.data.generate import draw_scenes

    h = load_benchmark("harness")
    calls = []

    def draw():
        calls.append(1)
        return draw_scenes(collision, scene_cfg, 2, 99)

    a = h.cached_scenes(tmp_path / "s.jsonl", draw)
    b = h.cached_scenes(tmp_path / "s.jsonl", draw)
    assert len(calls) == 1 and [s.scene_id for s in a] == [s.scene_id for s in b]


def test_every_benchmark_script_uses_the_harness_machine_line():
    for f in sorted((ROOT / "benchmarks").glob("*.py")):
        text = f.read_text()
        assert "platform.machine()" not in text or f.name == "harness.py", f.name
