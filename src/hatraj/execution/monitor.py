"""Online speed and separation monitoring (ISO/TS 15066) of an executing motion.

The time law times a path within the robot's limits only; this monitor, run at the
controller rate, scales the path's time by a speed override ``s`` in [0, 1] so that the
separation never falls below the protective distance, for every robot capsule and human
capsule pair::

    S_p = v_h (T_r + T_s) + v_r T_r + v_r T_s / 2 + C + Z

with ``v_h`` the human's speed toward the robot point (the tracked capsules' velocity,
finite differences low-passed over ``monitor.velocity_filter_s``, along the direction from
the human's closest point to the robot's; ``execution.human_speed`` when untracked, ISO
13855's worst case) and ``v_r`` the robot point's speed toward the human (its path
velocity times ``s``). The largest ``s`` with ``d >= S_p`` is the override the separation
allows (the separation of the binding pairs measured on the robot's meshes with
``collision.exact_check``: the capsules bound it from below, and the exact value decides,
as in the one verdict); the override follows it down as fast as the joint limits let the
scaled motion decelerate and rises at most ``monitor.resume_rate`` per second: a robot
passing a still person slowly creeps by. Where at most ``monitor.stop_override`` is allowed (0: the
separation is below the protective distance even at standstill) the robot brakes to a
protective stop and resumes once ``monitor.resume_override`` is allowed again. With
``monitor.retreat`` a robot point that does not close in on a human capsule it does not
touch is not bound by that pair: one moving away from it, or one moving along it while the
person holds still (the separation does not fall): a robot stopped close to a person may
back off.

Scaling keeps the path: the executed positions are the motion's at the playhead ``tau``
(``d tau / dt = s``), its velocity ``s q'(tau)`` and acceleration
``s^2 q''(tau) + s' q'(tau)``, with ``s'`` chosen within the acceleration and jerk limits
(the path's own motion is within them, so holding ``s`` is always feasible).

:class:`SeparationMonitor` is the function a control loop calls each tick (state + tracked
human -> override and the stop decision); :func:`play_monitored` plays a timed motion under
it against a human given as a function of time.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from hatraj.core.config import ExecutionConfig, MonitorConfig
from hatraj.execution.time_law import Motion
from hatraj.robot.geometry import segment_closest

__all__ = ["MonitorTick", "SeparationMonitor", "play_monitored", "protective_distance"]

_FK_STEP = 1e-4  # s: the robot points' velocity by a forward difference along the path
_RETREAT = 1e-3  # m/s: a robot point moving away from the human faster than this retreats
_STILL = 0.05  # m/s: a human point approaching slower than this holds still (tracking noise)


def protective_distance(v_h: np.ndarray, v_r: np.ndarray, ex: ExecutionConfig) -> np.ndarray:
    """``S_p`` (m) for the human's speed toward the robot ``v_h`` and the robot's toward the
    human ``v_r`` (m/s, broadcast)."""
    tr, ts = ex.reaction_time, ex.stopping_time
    return v_h * (tr + ts) + v_r * tr + v_r * ts / 2 + ex.intrusion + ex.uncertainty


def _pair_overrides(
    d: np.ndarray, v_h: np.ndarray, v_r: np.ndarray, away: np.ndarray, ex: ExecutionConfig
) -> np.ndarray:
    """Per pair the largest override with ``d >= S_p`` (broadcast arrays: separation ``d``,
    the human's and the robot point's speeds toward each other at override 1, m / m/s; inf
    where any override keeps it, or where the point retreats from a person it does not
    touch: ``away``)."""
    tr, ts = ex.reaction_time, ex.stopping_time
    budget = d - v_h * (tr + ts) - ex.intrusion - ex.uncertainty
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(
            v_r > 1e-9, budget / (v_r * (tr + ts / 2)), np.where(budget >= 0, np.inf, 0.0)
        )
    return np.where(away & (d > 0), np.inf, s)


@dataclasses.dataclass
class MonitorTick:
    """One controller tick: the override ``s`` and its rate ``s_dot`` (1/s), ``stop`` (a
    protective stop is commanded), the allowed override ``s_max``, and at the closest pair
    the ``separation`` and the ``protective`` distance (m, at the executed speed) with
    ``v_human`` / ``v_robot`` (m/s, toward each other)."""

    s: float
    s_dot: float
    stop: bool
    s_max: float
    separation: float
    protective: float
    v_human: float
    v_robot: float


class SeparationMonitor:
    """The online monitor of one robot (module doc): call :meth:`step` once per controller
    tick with the path state and the tracked human; :meth:`reset` before a new motion."""

    def __init__(
        self,
        collision: Any,
        ex: ExecutionConfig,
        cfg: MonitorConfig,
        rate_hz: float | None = None,
        exact: bool | None = None,
    ) -> None:
        """``collision``: the :class:`hatraj.robot.collision.CollisionModel` whose capsules
        are the robot's shape; ``rate_hz``: the controller rate (``execution.rate_hz``);
        ``exact``: the binding separations measured on the meshes (default
        ``collision.exact_check``; False: the capsules' lower bound decides)."""
        self.collision, self.ex, self.cfg = collision, ex, cfg
        self.dt = 1.0 / float(rate_hz or ex.rate_hz)
        self.acc_lim = np.asarray(ex.acceleration_limits, float)
        self.jerk_lim = np.asarray(ex.jerk_limits, float)
        self.radius = np.asarray(collision.caps.radius, float)
        # with collision.exact_check the separations that bind are measured on the meshes
        # (the capsules only bound them from below: a path planned plan_margin off a still
        # person on the meshes crept to a stop C + Z off it on the capsules)
        if exact is None:
            exact = bool(getattr(getattr(collision, "cfg", None), "exact_check", False))
        self._links = collision.exact.capsule_links() if exact else None
        self.reset()

    def reset(self, s: float = 1.0) -> None:
        """Forget the tracked velocities; start at override ``s``, at rest in ``s``."""
        self.s, self.s_dot, self.stopped = float(s), 0.0, False
        self._pts: np.ndarray | None = None
        self._vel: np.ndarray | None = None
        self._acc: np.ndarray | None = None

    def observe(self, human: np.ndarray) -> np.ndarray:
        """Track the human's capsules ``[N, 7]`` of this tick; their endpoint velocities
        ``[2N, 3]`` (m/s, low-passed finite differences; zero at the first tick)."""
        pts = np.concatenate([human[:, :3], human[:, 3:6]])
        if self._pts is None or self._pts.shape != pts.shape:
            self._vel = np.zeros_like(pts)
        else:
            raw = (pts - self._pts) / self.dt
            alpha = self.dt / (self.cfg.velocity_filter_s + self.dt)
            self._vel = self._vel + alpha * (raw - self._vel)
        self._pts = pts
        return self._vel

    def allowed(
        self, q: np.ndarray, qd: np.ndarray, human: np.ndarray, vel: np.ndarray
    ) -> tuple[float, float, float, float, float]:
        """``(s_max, separation, protective, v_h, v_r)``: the largest override the separation
        allows at ``q [6]`` moving along ``qd [6]`` (rad/s at override 1) among ``human
        [N, 7]`` with endpoint velocities ``vel [2N, 3]``; the rest at the pair that binds
        (the closest pair when none does), protective at override 1."""
        col, ex = self.collision, self.ex
        qs = np.stack([q, q + _FK_STEP * np.asarray(qd, float)])
        p1, p2 = col.capsules_world(qs)  # [2, C, 3]
        v1, v2 = (p1[1] - p1[0]) / _FK_STEP, (p2[1] - p2[0]) / _FK_STEP
        n = len(human)
        h1, h2 = human[None, :, :3], human[None, :, 3:6]
        w1, w2 = vel[None, :n], vel[None, n:]
        r1, r2 = p1[0][:, None], p2[0][:, None]
        a, b = segment_closest(r1, r2, h1, h2)  # [C, N]
        pr = r1 + a[..., None] * (r2 - r1)
        ph = h1 + b[..., None] * (h2 - h1)
        diff = pr - ph
        norm = np.maximum(np.linalg.norm(diff, axis=-1), 1e-9)
        u = diff / norm[..., None]  # from the human toward the robot
        d = norm - self.radius[:, None] - human[None, :, 6]
        vr = v1[:, None] + a[..., None] * (v2 - v1)[:, None]
        vh = w1 + b[..., None] * (w2 - w1)
        v_h = (
            np.maximum((vh * u).sum(-1), 0.0)
            if self.cfg.tracked
            else np.full(d.shape, ex.human_speed)
        )
        approach = -(vr * u).sum(-1)  # the robot point's speed toward the human (< 0: away)
        v_r = np.maximum(approach, 0.0)
        away = np.zeros(d.shape, bool)
        if self.cfg.retreat:  # a point that does not close in on a person it does not touch
            away = (approach < -_RETREAT) | ((approach <= _RETREAT) & (v_h <= _STILL))
        s_pair = _pair_overrides(d, v_h, v_r, away, ex)

        def binding() -> tuple[int, ...]:
            return np.unravel_index(
                int(np.argmin(s_pair if np.isfinite(s_pair).any() else d)), d.shape
            )

        k = binding()
        if self._links is not None:  # exact in the band: the binding pairs on the meshes
            measured = np.zeros((int(self._links.max()) + 1, n), bool)
            while s_pair[k] < 1.0 and not measured[self._links[k[0]], k[1]]:
                c, h = k
                link = self._links[c]
                measured[link, h] = True
                exact = self.collision.exact
                dm = float(exact.capsule_obstacle_distances(q, human, np.array([[c, h]]))[0])
                # every capsule of that link is at least as far as the link's mesh
                rows = self._links == link
                d[rows, h] = np.maximum(d[rows, h], dm)
                s_pair[rows, h] = _pair_overrides(
                    d[rows, h], v_h[rows, h], v_r[rows, h], away[rows, h], ex
                )
                k = binding()
        s_max = float(np.clip(s_pair[k], 0.0, 1.0))
        sp = float(protective_distance(v_h[k], v_r[k], ex))
        return s_max, float(d[k]), sp, float(v_h[k]), float(v_r[k])

    @staticmethod
    def _interval(a_lo: np.ndarray, a_hi: np.ndarray, qd: np.ndarray) -> tuple[float, float]:
        """The ``s'`` with ``a_lo <= s' q' <= a_hi`` for every joint that moves."""
        moving = np.abs(qd) > 1e-9
        x1 = np.where(moving, a_lo / np.where(moving, qd, 1.0), -np.inf)
        x2 = np.where(moving, a_hi / np.where(moving, qd, 1.0), np.inf)
        return float(np.max(np.minimum(x1, x2))), float(np.min(np.maximum(x1, x2)))

    def _rate_bounds(self, qd: np.ndarray, qdd: np.ndarray) -> tuple[float, float]:
        """The override rates ``s'`` (1/s) keeping ``s^2 q'' + s' q'`` within the
        acceleration limits and within one tick's jerk of the last commanded acceleration
        (the acceleration limits alone where the two disagree)."""
        base = self.s**2 * qdd
        prev = base + self.s_dot * qd if self._acc is None else self._acc
        acc = self._interval(-self.acc_lim - base, self.acc_lim - base, qd)
        step = self.jerk_lim * self.dt
        jerk = self._interval(prev - step - base, prev + step - base, qd)
        lo, hi = max(acc[0], jerk[0]), min(acc[1], jerk[1])
        return (lo, hi) if lo <= hi else acc

    def step(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        qdd: np.ndarray,
        human: np.ndarray | None,
        ahead: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> MonitorTick:
        """One tick at path state ``q``, ``qd = q'``, ``qdd = q''`` (``[6]``, rad, per unit
        of the motion's own time) among the tracked ``human [N, 7]`` (None: nobody seen):
        the new override and the stop decision. ``ahead``: ``(q, q')`` of the path
        ``monitor.lookahead_s`` further on at the current override; the override allowed
        there bounds this tick's too (the override cannot fall at once)."""
        cfg = self.cfg
        if human is None or len(human) == 0:
            s_max, d, sp, v_h, v_r = 1.0, np.inf, 0.0, 0.0, 0.0
        else:
            hum = np.asarray(human, float)
            vel = self.observe(hum)
            s_max, d, sp, v_h, v_r = self.allowed(q, qd, hum, vel)
            if ahead is not None:
                s_max = min(s_max, self.allowed(ahead[0], ahead[1], hum, vel)[0])
        if self.stopped and s_max >= cfg.resume_override:
            self.stopped = False
        elif not self.stopped and s_max <= cfg.stop_override:
            self.stopped = True
        target = 0.0 if self.stopped else s_max
        want = (target - self.s) / self.dt
        want = min(want, cfg.resume_rate)
        # approach the target with s' -> 0 (no acceleration step where it is reached): the
        # override's own second derivative is bounded by half the jerk limit over |q'|
        qd_abs = np.abs(np.asarray(qd, float))
        s_ddot = 0.5 * float(np.min(self.jerk_lim / np.maximum(qd_abs, 1e-9)))
        want = max(want, -float(np.sqrt(2.0 * s_ddot * max(self.s - target, 0.0))))
        lo, hi = self._rate_bounds(np.asarray(qd, float), np.asarray(qdd, float))
        s_dot = float(np.clip(want, lo, hi))
        s_new = float(np.clip(self.s + s_dot * self.dt, 0.0, 1.0))
        s_dot = (s_new - self.s) / self.dt
        self.s, self.s_dot = s_new, s_dot
        self._acc = s_new**2 * np.asarray(qdd, float) + s_dot * np.asarray(qd, float)
        sp = float(protective_distance(v_h, v_r * s_new, self.ex)) if np.isfinite(d) else 0.0
        return MonitorTick(s_new, s_dot, self.stopped, s_max, d, sp, v_h, v_r * s_new)


def _hermite(m: Motion, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The motion's position, velocity and acceleration at its own time ``tau`` (cubic
    Hermite positions between samples; velocity and acceleration interpolated linearly)."""
    t, q, v, a = m.time_from_start, m.positions, m.velocities, m.accelerations
    if tau <= t[0]:
        return q[0].copy(), v[0].copy(), a[0].copy()
    if tau >= t[-1]:
        return q[-1].copy(), v[-1].copy(), a[-1].copy()
    i = int(np.searchsorted(t, tau, side="right") - 1)
    h = t[i + 1] - t[i]
    x = (tau - t[i]) / h
    h00, h10 = 2 * x**3 - 3 * x**2 + 1, x**3 - 2 * x**2 + x
    h01, h11 = -2 * x**3 + 3 * x**2, x**3 - x**2
    pos = h00 * q[i] + h10 * h * v[i] + h01 * q[i + 1] + h11 * h * v[i + 1]
    return pos, (1 - x) * v[i] + x * v[i + 1], (1 - x) * a[i] + x * a[i + 1]


def play_monitored(
    motion: Motion,
    human_at: Callable[[float], np.ndarray | None],
    monitor: SeparationMonitor,
    timeout_s: float,
) -> tuple[dict[str, np.ndarray], list[MonitorTick]]:
    """Play ``motion`` under ``monitor`` at its controller rate from t = 0 until its end is
    reached or ``timeout_s`` passes, the human at each tick ``human_at(t)`` (capsules
    ``[N, 7]`` or None). Returns the executed samples (``time_from_start [K]``,
    ``positions / velocities / accelerations [K, 6]``, ``tau [K]`` the playhead in the
    motion's time) and one :class:`MonitorTick` per sample."""
    dt = monitor.dt
    monitor.reset()
    tau, t, end = 0.0, 0.0, motion.duration
    rows: list[tuple] = []
    ticks: list[MonitorTick] = []
    while True:
        q, qd, qdd = _hermite(motion, tau)
        qa, va, _ = _hermite(motion, tau + monitor.cfg.lookahead_s * monitor.s)
        tick = monitor.step(q, qd, qdd, human_at(t), ahead=(qa, va))
        rows.append((t, tau, q, tick.s * qd, tick.s**2 * qdd + tick.s_dot * qd))
        ticks.append(tick)
        if tau >= end - 1e-12 or t >= timeout_s:
            break
        tau = min(end, tau + tick.s * dt)
        t += dt
    out = {
        "time_from_start": np.array([r[0] for r in rows]),
        "tau": np.array([r[1] for r in rows]),
        "positions": np.array([r[2] for r in rows]),
        "velocities": np.array([r[3] for r in rows]),
        "accelerations": np.array([r[4] for r in rows]),
    }
    return out, ticks
