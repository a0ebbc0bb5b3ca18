"""A commanded motion executed under the online monitor: the playhead.

In a monitored cell the planner's motions are timed within the robot's limits only, and the
controller plays them at the speed override of :class:`~hatraj.execution.monitor.
SeparationMonitor`: at each controller tick the playhead ``tau`` (a fractional sample index
of the commanded stream, in the stream's own time) advances by the override ``s`` (one
sample at ``s = 1``, none at a protective stop). Replans switch in the stream's time: a new
:class:`~hatraj.execution.junction.Commanded` takes over when the playhead reaches its first
sample, so the junction the replan planned is executed exactly whatever the override did
meanwhile.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hatraj.execution.junction import Commanded
from hatraj.execution.monitor import MonitorTick, SeparationMonitor

__all__ = ["Playhead", "PlayheadTick"]


@dataclasses.dataclass
class PlayheadTick:
    """One executed controller tick: the commanded ``q``, ``qd``, ``qdd`` ``[6]`` (rad,
    rad/s, rad/s^2, after scaling), the playhead ``tau`` (samples) and the monitor's
    :class:`MonitorTick`."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: float
    monitor: MonitorTick


class Playhead:
    """The stream of commanded motions (each from its first sample on, the newest winning)
    played under ``monitor`` (module doc)."""

    def __init__(self, first: Commanded, monitor: SeparationMonitor) -> None:
        self.monitor = monitor
        self.rate = first.rate_hz
        self.segments: list[Commanded] = [first]
        self.tau = float(first.i0)
        self.leave_until = -1.0  # samples: the stream is a way out of a contact until here
        monitor.reset()

    @property
    def time(self) -> float:
        """The playhead in the stream's time (s)."""
        return self.tau / self.rate

    def add(self, cmd: Commanded, leave_until: int = -1) -> None:
        """``cmd`` takes over from its first sample (``cmd.i0``) on; ``leave_until``: up to
        this sample it is a way out of a contact (the monitor lets it yield to a person who
        moved into the robot, :meth:`SeparationMonitor.allowed`'s ``leaving``)."""
        if cmd.rate_hz != self.rate:
            raise ValueError(f"a {cmd.rate_hz} Hz motion in a {self.rate} Hz stream")
        self.segments = [s for s in self.segments if s.i0 < cmd.i0] + [cmd]
        self.leave_until = float(leave_until)

    def _sample(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # before the stream's first sample (an override rate probed below 0 at the start):
        # the first sample, held
        i = max(i, self.segments[0].i0)
        seg = next(s for s in reversed(self.segments) if s.i0 <= i)
        return seg.state(i)

    def state(self, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The stream's ``(q, q', q'')`` at fractional sample ``tau`` (cubic Hermite
        positions between samples, velocities and accelerations linear)."""
        i = int(np.floor(tau + 1e-12))
        x = tau - i
        q0, v0, a0 = self._sample(i)
        if x <= 1e-12:
            return q0, v0, a0
        q1, v1, a1 = self._sample(i + 1)
        h = 1.0 / self.rate
        h00, h10 = 2 * x**3 - 3 * x**2 + 1, x**3 - 2 * x**2 + x
        h01, h11 = -2 * x**3 + 3 * x**2, x**3 - x**2
        q = h00 * q0 + h10 * h * v0 + h01 * q1 + h11 * h * v1
        return q, (1 - x) * v0 + x * v1, (1 - x) * a0 + x * a1

    @property
    def at_end(self) -> bool:
        """The playhead is past the newest motion's last sample (it holds at rest)."""
        return self.tau >= self.segments[-1].end - 1e-9

    def tick(self, human: np.ndarray | None) -> PlayheadTick:
        """One controller tick among the tracked ``human [N, 7]`` (None: nobody seen): the
        executed state at the playhead, scaled by the monitor's new override; then the
        playhead advances by it."""
        q, qd, qdd = self.state(self.tau)
        look = self.monitor.cfg.lookahead_s * self.monitor.s * self.rate
        qa, va, _ = self.state(self.tau + look)
        m = self.monitor.step(
            q, qd, qdd, human, ahead=(qa, va), advance=lambda x: self.state(self.tau + x)[0],
            leaving=self.tau <= self.leave_until, later=not self.at_end,
        )  # fmt: skip
        out = PlayheadTick(q, m.s * qd, m.s**2 * qdd + m.s_dot * qd, self.tau, m)
        self.tau += m.s
        return out
