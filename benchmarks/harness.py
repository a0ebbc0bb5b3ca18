"""What the benchmark scripts share, so that each script is its question: the machine line of
a report, params with ``-S section.key=value`` overrides, new scenes drawn once and cached,
Markdown tables, and a report written as Markdown + JSON (atomically).

Scripts run as ``python benchmarks/<name>.py`` (this folder is then on ``sys.path``)::

    from harness import machine_specs, md_table, params_with, write_report
"""

from __future__ import annotations

import json
import os
import platform
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from hatraj.core.config import Params, apply_overrides, check_params, load_params
from hatraj.core.io import write_json_atomic, write_text_atomic

__all__ = ["cached_scenes", "machine_specs", "md_table", "params_with", "write_report"]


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


def cached_scenes(path: str | Path, draw: Callable[[], list]) -> list:
    """Scenes drawn once by ``draw()`` and kept as JSONL at ``path`` (a rerun on the same
    seed plans the same scenes without drawing them again)."""
    from hatraj.data.scene import load_scenes, scene_to_dict

    path = Path(path)
    if path.is_file():
        return load_scenes(path)
    scenes = draw()
    write_text_atomic("".join(json.dumps(scene_to_dict(s)) + "\n" for s in scenes), path)
    return scenes
