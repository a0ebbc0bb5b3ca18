"""What the benchmark scripts share, so that each script is its question: the machine line of
a report, params with ``-S section.key=value`` overrides, Markdown tables, and a report
written as Markdown + JSON (atomically).

Scripts run as ``python benchmarks/<name>.py`` (this folder is then on ``sys.path``)::

    from harness import machine_specs, md_table, params_with, write_report
"""

from __future__ import annotations

import argparse
import json
import os
import platform
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from hatraj.core.config import Params, apply_overrides, check_params, load_params
from hatraj.core.io import write_json_atomic, write_text_atomic
from hatraj.data.families import draw_family
from hatraj.data.scene import Scene, load_scenes, scene_to_dict

__all__ = [
    "add_run_args",
    "family_scenes",
    "machine_specs",
    "md_table",
    "params_with",
    "write_report",
]

SCENE_CACHE = Path("build/shifted_scenes")  # family draws, kept for every run compared on them


def add_run_args(ap: argparse.ArgumentParser, out: str) -> None:
    """The options every planner benchmark takes: ``--checkpoint``, ``--params``, ``-S
    section.key=value`` (repeatable, into ``set``) and ``--out`` (the report's stem)."""
    ap.add_argument("--checkpoint", default="models/consistency-jerk.ckpt")
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("-S", dest="set", action="append", default=[], help="section.key=value")
    ap.add_argument("--out", default=out)


def machine_specs() -> str:
    """The machine by its specs: ``"x86_64, 2 cores"`` (scripts add torch and the device)."""
    return f"{platform.machine()}, {os.cpu_count()} cores"


def params_with(path: str | Path, overrides: Iterable[str] = ()) -> Params:
    """``params.yaml`` at ``path`` with each ``section.key=value`` set, checked."""
    return check_params(apply_overrides(load_params(path), list(overrides)))


def md_table(header: Sequence[str], rows: Iterable[Sequence[Any]], right: int = 1) -> list[str]:
    """A Markdown table: ``header``, then ``rows`` (each cell ``str()``-ed); the first
    ``right`` columns left-aligned, the others right-aligned (numbers)."""
    align = ["---" if i < right else "---:" for i in range(len(header))]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(align) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return lines


def write_report(stem: str | Path, lines: Sequence[str], record: dict[str, Any]) -> None:
    """``<stem>.md`` (the lines) and ``<stem>.json`` (the record), each written atomically."""
    stem = Path(stem)
    write_json_atomic(record, stem.with_suffix(".json"))
    write_text_atomic("\n".join(lines).rstrip("\n") + "\n", stem.with_suffix(".md"))


def family_scenes(collision, params: Params, family: str, n: int, seed: int) -> list[Scene]:
    """``n`` scenes of a shifted ``family`` drawn from ``seed``
    (:func:`hatraj.data.families.draw_family`), drawn once and kept under
    :data:`SCENE_CACHE` (the same draw for every planner setting compared on them; a longer
    draw of the same seed serves a shorter one: draws are sequential)."""
    f = SCENE_CACHE / f"{family}-{seed}-{n}.jsonl"
    if f.exists():
        return load_scenes(f)
    for g in sorted(f.parent.glob(f"{family}-{seed}-*.jsonl")):
        if int(g.stem.rsplit("-", 1)[1]) >= n:
            return load_scenes(g)[:n]
    scenes = draw_family(collision, params, family, n, seed)
    f.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic("".join(json.dumps(scene_to_dict(s)) + "\n" for s in scenes), f)
    return scenes
