"""Small file helpers shared by the stages: atomic writes (text, JSON, any writer)."""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

__all__ = ["atomic_path", "write_json_atomic", "write_text_atomic"]


@contextlib.contextmanager
def atomic_path(path: str | Path, suffix: str = "") -> Iterator[Path]:
    """A temp path in ``path``'s folder (``.NAME.tmp-PID`` + ``suffix``, e.g. ``.png`` for
    writers that read the format from the name) for the block to write; renamed onto
    ``path`` when the block succeeds, removed when it fails: a reader never sees a
    half-written file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}{suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text_atomic(text: str, path: str | Path) -> None:
    """Write ``text`` to ``path`` via a temp file in the same folder and rename."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_json_atomic(obj: Any, path: str | Path) -> None:
    """Write ``obj`` as pretty JSON via a temp file and rename."""
    write_text_atomic(json.dumps(obj, indent=2, sort_keys=True) + "\n", path)
