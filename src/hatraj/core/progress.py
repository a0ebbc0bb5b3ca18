"""Progress of long work that shows in a terminal and in a log file.

In a terminal a ``rich`` bar per task; when the output is a file or a pipe (``dvc repro >
log``, CI) a rich bar prints nothing useful, so one line per task is printed at most every
``every_s`` seconds and at completion: ``[label] done/total, elapsed, ETA``.
"""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO

__all__ = ["LineProgress", "StageProgress", "eta_line"]


def eta_line(label: str, done: int, total: int | None, elapsed_s: float, extra: str = "") -> str:
    """``[label] done/total (pct) elapsed, ETA`` (ETA from the mean rate so far)."""
    if total:
        eta = elapsed_s / done * (total - done) if done else float("nan")
        head = f"[{label}] {done}/{total} ({100.0 * done / total:.0f} %)"
        tail = f"elapsed {elapsed_s:.0f} s, ETA {eta:.0f} s"
    else:
        head, tail = f"[{label}] {done}", f"elapsed {elapsed_s:.0f} s"
    return " ".join(p for p in (head, extra, tail) if p)


class LineProgress:
    """Periodic one-line progress for non-terminal output (see module doc)."""

    def __init__(self, stream: TextIO | None = None, every_s: float = 30.0) -> None:
        self.stream = stream or sys.stdout
        self.every_s = every_s
        self._start: dict[str, float] = {}
        self._last: dict[str, float] = {}

    def update(self, label: str, done: int, total: int | None, extra: str = "") -> None:
        now = time.perf_counter()
        t0 = self._start.setdefault(label, now)
        finished = total is not None and done >= total
        if finished or now - self._last.get(label, -1e18) >= self.every_s:
            self._last[label] = now
            print(eta_line(label, done, total, now - t0, extra), file=self.stream, flush=True)


class StageProgress:
    """Context manager: ``update(label, done, total, extra="")`` draws a rich bar per label
    in a terminal and prints :class:`LineProgress` lines otherwise."""

    def __init__(self, every_s: float = 30.0, terminal: bool | None = None) -> None:
        self.terminal = sys.stdout.isatty() if terminal is None else terminal
        self.every_s = every_s
        self._bar: Any = None
        self._tasks: dict[str, Any] = {}
        self._lines = LineProgress(every_s=every_s)

    def __enter__(self) -> StageProgress:
        if self.terminal:
            from rich.progress import (
                BarColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self._bar = Progress(
                TextColumn("[bold]{task.description}"),
                BarColumn(),
                TextColumn("{task.completed}/{task.total}"),
                TextColumn("{task.fields[extra]}"),
                TimeElapsedColumn(),
                TimeRemainingColumn(),
            )
            self._bar.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.__exit__(*exc)

    def update(self, label: str, done: int, total: int | None, extra: str = "") -> None:
        if self._bar is None:
            self._lines.update(label, done, total, extra)
            return
        if label not in self._tasks:
            self._tasks[label] = self._bar.add_task(label, total=total, extra=extra)
        self._bar.update(self._tasks[label], completed=done, total=total, extra=extra)
