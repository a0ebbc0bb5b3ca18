"""Junctions between commanded motions: switch to a new plan, or stop, without a jump.

A :class:`Commanded` motion lives on the controller's sample grid (absolute sample index
``i``, time ``i / rate_hz``). Replanning replaces the commanded motion from a switch sample
``i_s`` on by

- :func:`blend`: a cross-fade ``q = (1 - sigma) q_old + sigma q_new`` over ``W`` seconds
  with the quintic smoothstep ``sigma`` (``sigma' = sigma'' = 0`` at both ends), velocities
  and accelerations by the product rule: at ``i_s`` position, velocity and acceleration are
  the old motion's, after ``W`` the new one's, so the junction is continuous in all three;
- :func:`brake`: the executing path re-timed by ``phi`` with ``phi' = 1 - sigma(tau / B)``
  (from full speed to rest in ``B`` seconds along the same geometry, the same C2 joint).

:func:`within_limits` checks velocity, acceleration and the finite-difference jerk of the
samples across the junction.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hatraj.core.config import ExecutionConfig
from hatraj.execution.time_law import Motion
from hatraj.robot.ur5 import DOF

__all__ = ["Commanded", "blend", "brake", "quintic_hermite", "smoothstep", "within_limits"]


def quintic_hermite(q0, v0, a0, q1, v1, a1, h: float, x):
    """The quintic through ``(q, q', q'')`` at both ends of an interval of ``h`` s, at the
    fraction ``x`` in [0, 1] (arrays broadcast: rad, rad/s, rad/s^2)."""
    x2 = x * x
    x3 = x2 * x
    x4, x5 = x3 * x, x3 * x2
    return (
        (1 - 10 * x3 + 15 * x4 - 6 * x5) * q0
        + (x - 6 * x3 + 8 * x4 - 3 * x5) * h * v0
        + (0.5 * x2 - 1.5 * x3 + 1.5 * x4 - 0.5 * x5) * h * h * a0
        + (0.5 * x3 - x4 + 0.5 * x5) * h * h * a1
        + (-4 * x3 + 7 * x4 - 3 * x5) * h * v1
        + (10 * x3 - 15 * x4 + 6 * x5) * q1
    )


def smoothstep(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic smoothstep ``sigma(u) = 10 u^3 - 15 u^4 + 6 u^5`` on [0, 1] (held outside) and
    its first two derivatives in ``u``."""
    u = np.clip(np.asarray(u, float), 0.0, 1.0)
    s = u**3 * (10 - 15 * u + 6 * u**2)
    ds = 30 * u**2 * (1 - u) ** 2
    dds = 60 * u * (1 - u) * (1 - 2 * u)
    return s, ds, dds


@dataclasses.dataclass
class Commanded:
    """Commanded joint states from sample ``i0`` on: ``q``, ``qd``, ``qdd`` ``[N, 6]``
    (rad, rad/s, rad/s^2) at times ``(i0 + n) / rate_hz``; after its last sample it holds
    the last position at rest."""

    i0: int
    rate_hz: float
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray

    @classmethod
    def at_rest(cls, q: np.ndarray, i0: int, rate_hz: float) -> Commanded:
        z = np.zeros((1, DOF))
        return cls(i0, rate_hz, np.asarray(q, float)[None].copy(), z, z.copy())

    @classmethod
    def from_motion(cls, m: Motion, i0: int) -> Commanded:
        return cls(i0, m.rate_hz, m.positions, m.velocities, m.accelerations)

    @property
    def end(self) -> int:
        """The index of the last sample (held after it)."""
        return self.i0 + len(self.q) - 1

    def index(self, t: float) -> int:
        """The sample index of time ``t`` (s), rounded."""
        return round(t * self.rate_hz)

    def state(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, qd, qdd)`` at sample ``i`` (>= ``i0``)."""
        if i < self.i0:
            raise ValueError(f"sample {i} precedes the motion's first sample {self.i0}")
        n = i - self.i0
        if n >= len(self.q):
            z = np.zeros(DOF)
            return self.q[-1].copy(), z, z.copy()
        return self.q[n].copy(), self.qd[n].copy(), self.qdd[n].copy()

    def states(self, i: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """States ``[len(i), 6]`` at fractional sample indices ``i`` (positions by the
        quintic Hermite through both samples' position, velocity and acceleration, so a
        stream re-sampled between its samples keeps its jerk: linear positions put a kink
        at every sample, 1.12x the jerk limit in a recorded brake; velocities and
        accelerations linear; held at rest after the end)."""
        x = np.asarray(i, float) - self.i0
        if np.any(x < -1e-9):
            raise ValueError("a sample before the motion's first")
        n = len(self.q) - 1
        lo = np.clip(np.floor(x).astype(int), 0, n)
        hi = np.minimum(lo + 1, n)
        w = np.clip(x - lo, 0.0, 1.0)[:, None]
        out = [
            quintic_hermite(
                self.q[lo], self.qd[lo], self.qdd[lo], self.q[hi], self.qd[hi], self.qdd[hi],
                1.0 / self.rate_hz, w,
            )
        ]  # fmt: skip
        for a in (self.qd, self.qdd):
            out.append((1 - w) * a[lo] + w * a[hi])
        after = x >= n
        out[1][after] = 0.0
        out[2][after] = 0.0
        return out[0], out[1], out[2]

    def tail(self, i: int) -> Commanded:
        """The motion from sample ``i`` on."""
        n = max(0, min(i - self.i0, len(self.q) - 1))
        if i >= self.end:
            return Commanded.at_rest(self.q[-1], i, self.rate_hz)
        return Commanded(i, self.rate_hz, self.q[n:], self.qd[n:], self.qdd[n:])

    def until(self, i: int) -> Commanded:
        """The motion's samples before ``i`` (the part that was executed)."""
        n = max(0, min(i - self.i0, len(self.q)))
        return Commanded(self.i0, self.rate_hz, self.q[:n], self.qd[:n], self.qdd[:n])


def blend(old: Commanded, new: Motion, i_s: int, window_s: float) -> Commanded:
    """From sample ``i_s`` on: ``old`` cross-faded into ``new`` (which starts at
    ``i_s``) over ``window_s`` seconds (module doc); ``new`` after the window."""
    rate = old.rate_hz
    w = max(1, round(window_s * rate))
    n = max(len(new.positions), w + 1)
    idx = i_s + np.arange(n)
    qo, vo, ao = old.states(idx)
    k = np.minimum(np.arange(n), len(new.positions) - 1)
    qn, vn, an = new.positions[k].copy(), new.velocities[k].copy(), new.accelerations[k].copy()
    past = np.arange(n) >= len(new.positions)
    vn[past] = 0.0
    an[past] = 0.0
    win = w / rate
    s, ds, dds = smoothstep(np.arange(n) / w)
    s, ds, dds = s[:, None], ds[:, None] / win, dds[:, None] / win**2
    dq = qn - qo
    q = (1 - s) * qo + s * qn
    qd = (1 - s) * vo + s * vn + ds * dq
    qdd = (1 - s) * ao + s * an + 2 * ds * (vn - vo) + dds * dq
    q[0], qd[0], qdd[0] = old.state(i_s)  # exactly the old state at the switch
    return Commanded(i_s, rate, q, qd, qdd)


def brake(old: Commanded, i_s: int, duration_s: float) -> Commanded:
    """From sample ``i_s`` on: ``old``'s path re-timed to stop in ``duration_s`` seconds
    (``phi' = 1 - sigma``), then at rest."""
    rate = old.rate_hz
    nb = max(1, round(duration_s * rate))
    b = nb / rate
    tau = np.arange(nb + 1) / rate
    u = tau / b
    s, ds, _ = smoothstep(u)
    big_s = np.clip(u, 0, 1) ** 4 * (2.5 - 3 * np.clip(u, 0, 1) + np.clip(u, 0, 1) ** 2)
    phi = tau - b * big_s  # s: time travelled along the old motion
    dphi = 1.0 - s
    ddphi = -ds / b
    qo, vo, ao = old.states(i_s + phi * rate)
    q = qo
    qd = vo * dphi[:, None]
    qdd = ao * (dphi**2)[:, None] + vo * ddphi[:, None]
    q[0], qd[0], qdd[0] = old.state(i_s)
    qd[-1] = qdd[-1] = 0.0
    return Commanded(i_s, rate, q, qd, qdd)


def within_limits(
    before: np.ndarray | None, motion: Commanded, cfg: ExecutionConfig, slack: float = 1e-6
) -> bool:
    """Velocity, acceleration and finite-difference jerk of ``motion`` within
    ``execution``'s limits, the jerk across the junction included (``before``: the
    commanded acceleration [6] at the sample before ``motion``'s first, or None)."""
    vl = np.asarray(cfg.velocity_limits) * (1 + slack)
    al = np.asarray(cfg.acceleration_limits) * (1 + slack)
    jl = np.asarray(cfg.jerk_limits) * (1 + slack)
    acc = motion.qdd if before is None else np.concatenate([before[None], motion.qdd])
    jerk = np.diff(acc, axis=0) * motion.rate_hz
    return bool(
        np.all(np.abs(motion.qd) <= vl)
        and np.all(np.abs(motion.qdd) <= al)
        and np.all(np.abs(jerk) <= jl)
    )
