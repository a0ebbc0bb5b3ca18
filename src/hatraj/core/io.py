"""Small file helpers shared by the stages: atomic text and JSON writes."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

__all__ = ["write_json_atomic", "write_text_atomic"]


def write_text_atomic(text: str, path: str | Path) -> None:
    """Write ``text`` to ``path`` via a temp file in the same folder and rename (a reader
    never sees a half-written file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_json_atomic(obj: Any, path: str | Path) -> None:
    """Write ``obj`` as pretty JSON via a temp file and rename."""
    write_text_atomic(json.dumps(obj, indent=2, sort_keys=True) + "\n", path)
