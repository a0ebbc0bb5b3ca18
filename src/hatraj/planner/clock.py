"""One planning call's deadline and the time of each of its stages.

Every stage of :meth:`hatraj.planner.Planner.plan_batch` runs inside :meth:`Clock.stage`,
which adds its wall time (ms) to the ``timing_ms`` of each scene it worked for (split evenly
when it worked for several at once); the anytime loop asks :meth:`Clock.expired` before each
bounded step (a sampling round, one candidate's strict check, one refinement iteration, the
fallback planner's loop), so a call ends within its deadline plus one such step.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterator, Sequence

__all__ = ["Clock"]


class Clock:
    """Wall clock of one call from its construction; ``deadline_ms`` 0 or None: none."""

    def __init__(self, deadline_ms: float | None = None) -> None:
        self.t0 = time.perf_counter()
        self.deadline_ms = float(deadline_ms) if deadline_ms else math.inf
        if self.deadline_ms < 0:
            raise ValueError(f"deadline_ms must be >= 0 (0 = none), got {deadline_ms}")
        self.cut: str = ""  # the stage during which the deadline was first found reached

    @property
    def bounded(self) -> bool:
        return math.isfinite(self.deadline_ms)

    def elapsed_ms(self) -> float:
        return 1e3 * (time.perf_counter() - self.t0)

    def left_s(self) -> float:
        """Seconds left before the deadline (``inf`` without one; >= 0)."""
        return max(0.0, (self.deadline_ms - self.elapsed_ms()) / 1e3)

    def expired(self, reserve_ms: float = 0.0) -> bool:
        """Whether the deadline less ``reserve_ms`` (time kept for a later stage) has passed
        (always False without a deadline)."""
        return self.bounded and self.elapsed_ms() >= self.deadline_ms - reserve_ms

    def test(self, reserve_ms: float = 0.0):
        """``expired`` with that reserve as a no-argument callable (None without a deadline:
        nothing to test)."""
        return (lambda: self.expired(reserve_ms)) if self.bounded else None

    @contextlib.contextmanager
    def stage(self, name: str, timings: Sequence[dict[str, float]]) -> Iterator[None]:
        """Time the block as stage ``name`` of the scenes whose ``timing_ms`` dicts are
        ``timings`` (each gets an equal share, in ms); remembers the first stage in which the
        deadline is found reached."""
        t = time.perf_counter()
        try:
            yield
        finally:
            ms = 1e3 * (time.perf_counter() - t)
            for tm in timings:
                tm[name] = tm.get(name, 0.0) + ms / max(len(timings), 1)
            if not self.cut and self.expired():
                self.cut = name
