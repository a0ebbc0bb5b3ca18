"""Online speed and separation monitoring (ISO/TS 15066) of an executing motion.

The time law times a path within the robot's limits only; this monitor, run at the
controller rate, scales the path's time by a speed override ``s`` in [0, 1] so that the
separation never falls below the protective distance, for every robot capsule and human
capsule pair::

    S_p = v_h (T_r + T_s) + v_r T_r + v_r T_s / 2 + C + Z

with ``v_h`` the human's speed toward the robot point (the tracked capsules' velocity,
finite differences low-passed over ``monitor.velocity_filter_s``, along the direction from
the human's closest point to the robot's; ``execution.human_speed`` when untracked, ISO
13855's worst case), ``v_r`` the robot point's speed toward the human (its path velocity
times ``s``) and ``T_s`` the robot's stopping time: with ``monitor.stopping: limits`` the
time this monitor needs to bring the override from its value now to 0 within the joint
limits at the path state (:meth:`OverrideFall.time_to_stop`: a robot crawling toward a hand
stops in tens of ms), at most ``execution.stopping_time``; with ``fixed``
``execution.stopping_time`` at every speed. The largest ``s`` with ``d >= S_p`` is the
override the separation allows (the separation of the binding pairs measured on the robot's
meshes with ``collision.exact_check``: the capsules bound it from below, and the exact
value decides, as in the one verdict), within the braking envelope
(:func:`_pair_overrides`: the override cannot fall at once, so it falls before the allowed
one does); the override follows it down as fast as the joint limits let the executed
samples decelerate and rises at most ``monitor.resume_rate`` per second, landing softly: a
robot passing a still person slowly creeps by. Where at most ``monitor.stop_override`` is
allowed (0: the separation is below the protective distance even at standstill) the robot
brakes to a protective stop and resumes once ``monitor.resume_override`` is allowed again.
With ``monitor.retreat`` a robot point that does not close in on a human capsule it does
not touch is not bound by that pair where it moves away from it (at the current override)
faster than the person approaches, or from a still person (the separation grows): a robot
stopped close to a person may back off, while one moving along a still person inside ``C +
Z`` stops (it used to creep along: 4 mm inside the protective distance on a recorded
handover).

Scaling keeps the path: the executed positions are the motion's at the playhead ``tau``
(``d tau / dt = s``), its velocity ``s q'(tau)`` and acceleration
``s^2 q''(tau) + s' q'(tau)``, with ``s'`` chosen within the acceleration and jerk limits
(the path's own motion is within them, so holding ``s`` is always feasible); with the
playhead's ``advance`` (the next sample's position) the limits hold for the executed
samples' finite differences, the stream a servo controller receives.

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

__all__ = [
    "MonitorTick",
    "OverrideFall",
    "SeparationMonitor",
    "play_monitored",
    "protective_distance",
]

_FK_STEP = 1e-4  # s: the robot points' velocity by a forward difference along the path
_RETREAT = 1e-3  # m/s: a robot point moving away from the human faster than this retreats
_STILL = 0.05  # m/s: a human point approaching slower than this holds still (tracking noise)


def protective_distance(v_h: np.ndarray, v_r: np.ndarray, ex: ExecutionConfig) -> np.ndarray:
    """``S_p`` (m) for the human's speed toward the robot ``v_h`` and the robot's toward the
    human ``v_r`` (m/s, broadcast)."""
    tr, ts = ex.reaction_time, ex.stopping_time
    return v_h * (tr + ts) + v_r * tr + v_r * ts / 2 + ex.intrusion + ex.uncertainty


@dataclasses.dataclass(frozen=True)
class OverrideFall:
    """How fast the override can fall from ``s`` (the joint limits at the path state): its
    largest fall rate ``r`` (1/s) and the change of that rate ``a`` (1/s^2) of a fall that
    starts and ends at rest (whatever the override does now: the envelope does not depend
    on its own last step, which would let it chatter)."""

    s: float
    r: float
    a: float

    def time_to_stop(self) -> float:
        """s until the override reaches 0 falling as fast as it can."""
        h1 = self.r / self.a
        if self.s <= 0.5 * self.r * h1:
            return float(np.sqrt(2.0 * self.s / self.a))
        return float(h1 + (self.s - 0.5 * self.r * h1) / self.r)

    def fallen(self, h: np.ndarray) -> np.ndarray:
        """The largest fall of the override within ``h`` s (broadcast; inf for inf)."""
        r, a = self.r, self.a
        h1 = r / a
        with np.errstate(invalid="ignore"):
            return np.where(h <= h1, 0.5 * a * h**2, 0.5 * r * h1 + r * (h - h1))


def _pair_overrides(
    d: np.ndarray,
    v_h: np.ndarray,
    v_r: np.ndarray,
    away: np.ndarray,
    ex: ExecutionConfig,
    fall: OverrideFall | None = None,
    a_h: np.ndarray | None = None,
    yielding: np.ndarray | None = None,
) -> np.ndarray:
    """Per pair the largest override with ``d >= S_p`` (broadcast arrays: separation ``d``,
    the human's and the robot point's speeds toward each other at override 1, m / m/s; inf
    where any override keeps it, or where the point retreats from a person it does not
    touch: ``away``). ``fall``: the override cannot fall at once, so it is bounded by the
    braking envelope too: the separation closing at today's speeds (``v_h + s v_r``), for
    every ``h`` until the budget ``d - v_h (T_r + T_s) - C - Z`` is spent the override
    allowed ``h`` s later plus how far it can fall meanwhile, and by then it must have
    fallen to 0 (convex in ``h``: its minimum in closed form). ``a_h``: the human's tracked
    acceleration toward the robot (m/s^2): where it is positive the envelope predicts the
    speed growing at it, up to ``execution.human_speed`` (ISO 13855's), and is measured on a
    grid of ``h`` (:func:`_accelerating_envelope`). ``yielding``: pairs in contact that the
    robot point leaves faster than the person closes in (inf: a robot yields to a person who
    moved into it)."""
    tr, ts = ex.reaction_time, ex.stopping_time
    budget = d - v_h * (tr + ts) - ex.intrusion - ex.uncertainty
    k = tr + ts / 2
    moving = v_r > 1e-9
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(moving, budget / (v_r * k), np.where(budget >= 0, np.inf, 0.0))
        if fall is not None and fall.r > 0 and fall.a > 0:
            closing = v_h + fall.s * v_r
            spent = np.where(closing > 1e-9, np.maximum(budget, 0.0) / closing, np.inf)
            slope = np.where(moving, closing / (v_r * k), 0.0)  # the allowed one's fall, 1/s
            h = np.where(slope >= fall.r, spent, np.minimum(slope / fall.a, spent))
            h = np.where(np.isfinite(h), h, 0.0)
            env = np.where(moving, s - slope * h + fall.fallen(h), fall.fallen(spent))
            s = np.where(budget >= 0, np.minimum(s, env), s)
            if a_h is not None and np.any(a_h > 0):
                acc = _accelerating_envelope(d, v_h, v_r, a_h, ex, fall)
                s = np.where((a_h > 0) & (budget >= 0), np.minimum(s, acc), s)
    free = away & (d > 0)
    if yielding is not None:
        free = free | yielding
    return np.where(free, np.inf, s)


_GRID = 24  # points of the accelerating envelope's horizon


def _accelerating_envelope(
    d: np.ndarray,
    v_h: np.ndarray,
    v_r: np.ndarray,
    a_h: np.ndarray,
    ex: ExecutionConfig,
    fall: OverrideFall,
) -> np.ndarray:
    """The braking envelope of :func:`_pair_overrides` for a person speeding up toward the
    robot at ``a_h`` (m/s^2, up to ``execution.human_speed``): on a grid of ``h`` up to the
    time the override needs to reach 0, the override allowed then plus its fall meanwhile,
    and its fall by the time the budget is spent (interpolated between grid points)."""
    tr, ts = ex.reaction_time, ex.stopping_time
    k, total = tr + ts / 2, tr + ts
    h = np.linspace(0.0, max(fall.time_to_stop(), 1e-6), _GRID)  # [K]
    v0, vr, ah, dd = (x[..., None] for x in (v_h, v_r, a_h, d))
    cap = np.maximum(v0, ex.human_speed)
    with np.errstate(divide="ignore", invalid="ignore"):
        th = np.where(ah > 0, np.maximum(cap - v0, 0.0) / ah, np.inf)
        hc = np.minimum(h, th)
        walked = v0 * hc + 0.5 * ah * hc**2 + cap * (h - hc)  # the person's approach, m
        speed = v0 + ah * hc
        budget = dd - walked - fall.s * vr * h - speed * total - ex.intrusion - ex.uncertainty
        fallen = fall.fallen(h)
        env = np.where((budget >= 0) & (vr > 1e-9), budget / (vr * k) + fallen, np.inf).min(-1)
        neg = budget < 0
        first = np.argmax(neg, axis=-1)  # the first grid point past the spent budget
        hit = neg.any(-1) & (first > 0)
        i0 = np.maximum(first - 1, 0)
        b0 = np.take_along_axis(budget, i0[..., None], -1)[..., 0]
        b1 = np.take_along_axis(budget, first[..., None], -1)[..., 0]
        h0 = h[i0] + (h[first] - h[i0]) * b0 / np.where(b0 > b1, b0 - b1, 1.0)
        env = np.where(hit, np.minimum(env, fall.fallen(h0)), env)
    return env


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
    stopping_time: float = 0.0  # s, the T_s of this tick's protective distance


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
        self._hacc: np.ndarray | None = None  # endpoint accelerations [2N, 3] (m/s^2)
        self._acc: np.ndarray | None = None
        self._dq: np.ndarray | None = None  # the last executed step q_k - q_{k-1} (rad)
        self._a_fd: np.ndarray | None = None  # its second difference / dt^2 (rad/s^2)

    def observe(self, human: np.ndarray) -> np.ndarray:
        """Track the human's capsules ``[N, 7]`` of this tick; their endpoint velocities
        ``[2N, 3]`` (m/s, low-passed finite differences; zero at the first tick)."""
        pts = np.concatenate([human[:, :3], human[:, 3:6]])
        if self._pts is None or self._pts.shape != pts.shape:
            self._vel = np.zeros_like(pts)
            self._hacc = np.zeros_like(pts)
        else:
            raw = (pts - self._pts) / self.dt
            alpha = self.dt / (self.cfg.velocity_filter_s + self.dt)
            vel = self._vel + alpha * (raw - self._vel)
            # the acceleration: the filtered velocity's differences, low-passed the same way
            self._hacc = self._hacc + alpha * ((vel - self._vel) / self.dt - self._hacc)
            self._vel = vel
        self._pts = pts
        return self._vel

    def allowed(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        human: np.ndarray,
        vel: np.ndarray,
        fall: OverrideFall | None = None,
        leave: np.ndarray | None = None,
        ex: ExecutionConfig | None = None,
        leaving: bool = False,
    ) -> tuple[float, float, float, float, float]:
        """``(s_max, separation, protective, v_h, v_r)``: the largest override the separation
        allows at ``q [6]`` moving along ``qd [6]`` (rad/s at override 1) among ``human
        [N, 7]`` with endpoint velocities ``vel [2N, 3]`` (``fall``: within the braking
        envelope, :func:`_pair_overrides`; ``leave [6]``: where the path is at rest, the way it
        leaves it, for ``monitor.retreat``; ``ex``: the execution settings with this tick's
        ``T_s``, default ``execution``'s); the rest at the pair that binds (the closest pair
        when none does), protective at override 1."""
        col, ex = self.collision, ex or self.ex
        lead = np.asarray(qd, float)
        at_rest = leave is not None and float(np.max(np.abs(lead))) < 1e-9
        if at_rest:  # the direction a path at rest here leaves in (scaled to 1 rad/s)
            lead = np.asarray(leave, float)
            lead = lead / max(float(np.max(np.abs(lead))), 1e-300)
        qs = np.stack([q, q + _FK_STEP * lead])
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
        a_h = None
        if self.cfg.tracked and self.cfg.human_acceleration and self._hacc is not None:
            g1, g2 = self._hacc[None, :n], self._hacc[None, n:]
            a_h = np.maximum(((g1 + b[..., None] * (g2 - g1)) * u).sum(-1), 0.0)
        v_h = (
            np.maximum((vh * u).sum(-1), 0.0)
            if self.cfg.tracked
            else np.full(d.shape, ex.human_speed)
        )
        approach = -(vr * u).sum(-1)  # the robot point's speed toward the human (< 0: away)
        v_r = np.zeros(d.shape) if at_rest else np.maximum(approach, 0.0)
        away = np.zeros(d.shape, bool)
        if self.cfg.retreat:  # a point whose separation from a person it does not touch
            # grows: it moves away (at the current override) faster than the person
            # approaches, or a still person and the path leads away (a stopped robot backs off)
            s_now = 0.0 if at_rest else (self.s if fall is None else fall.s)
            away = v_h + s_now * approach < -_RETREAT
            away |= (v_h <= _STILL) & (approach < -_RETREAT)
        # ``leaving``: the path is a way out of a contact a person made (the planner's,
        # checked to open every close pair): a touching point that, at full override, opens
        # the contact faster than the person closes it yields (ISO/TS 15066 allows no
        # contact under SSM; staying in it is the worse of the two)
        yielding = None
        if self.cfg.retreat and leaving:
            # the way out was checked to open every close pair on fine samples: it leads
            # away even where its first-order rate is tiny (a pair at a stationary point of
            # its distance, which only the second order opens)
            away |= (v_h <= _STILL) & (approach < 0.0)
            yielding = (d <= 0) & (approach < -v_h)
            if self._links is not None and yielding.any():  # in contact on the meshes only
                pairs = np.argwhere(yielding)
                dm = self.collision.exact.capsule_obstacle_distances(q, human, pairs)
                yielding[tuple(pairs[dm > 0].T)] = False
        s_pair = _pair_overrides(d, v_h, v_r, away, ex, fall, a_h, yielding)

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
                    d[rows, h],
                    v_h[rows, h],
                    v_r[rows, h],
                    away[rows, h],
                    ex,
                    fall,
                    None if a_h is None else a_h[rows, h],
                    None if yielding is None else yielding[rows, h],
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

    def _landing(self, accel: float, gap: float) -> float:
        """The largest override rate (1/s) from which it still stops within ``gap`` (>= 0)
        slowing at ``accel`` (1/s^2) from the next tick on: ``v dt + v^2 / (2 accel)``."""
        ad = accel * self.dt
        return float(np.sqrt(ad * ad + 2.0 * accel * max(gap, 0.0)) - ad)

    def _override_accel(self, qd: np.ndarray) -> float:
        """The override's largest second derivative (1/s^2): half the jerk limit over
        ``|q'|`` (the rest is the path's own jerk)."""
        return 0.5 * float(np.min(self.jerk_lim / np.maximum(np.abs(qd), 1e-9)))

    def fall(self, qd: np.ndarray, qdd: np.ndarray) -> OverrideFall:
        """How fast the override can fall from now at path state ``qd``, ``qdd`` ``[6]``
        (:class:`OverrideFall`: the acceleration limits less the path's own ``s^2 q''``
        bound its rate, :meth:`_override_accel` the rate's change)."""
        moving = np.abs(qd) > 1e-9
        if not moving.any():
            return OverrideFall(self.s, 0.0, 0.0)
        room = np.maximum(self.acc_lim - self.s**2 * np.abs(qdd), 0.0)
        r = float(np.min(room[moving] / np.abs(qd[moving])))
        # a fall that ends at rest: the rate ramps up and back down, at half the change
        return OverrideFall(self.s, r, 0.5 * self._override_accel(qd))

    def stopping(self, fall: OverrideFall | None) -> ExecutionConfig:
        """The execution settings with this tick's ``T_s``: ``monitor.stopping: limits``
        the override's fall to 0 from now (``fall``), at most ``execution.stopping_time``
        (where the path's own deceleration leaves the override little room the fall model
        alone would say seconds); ``fixed`` ``execution.stopping_time``."""
        if self.cfg.stopping == "fixed" or fall is None:
            return self.ex
        if fall.s <= 0:  # at rest
            ts = 0.0
        elif fall.r > 0 and fall.a > 0:
            ts = min(fall.time_to_stop(), self.ex.stopping_time)
        else:  # no room to fall (the path at its own limits), or a path at rest here
            ts = self.ex.stopping_time
        return dataclasses.replace(self.ex, stopping_time=ts)

    def _rate_bounds(self, qd: np.ndarray, qdd: np.ndarray, x0: float) -> tuple[float, float]:
        """The override rates ``s'`` (1/s) keeping the executed acceleration
        ``(s + s' dt)^2 q'' + s' q'`` (the new override's: linear in ``s'`` about ``x0``)
        within the acceleration limits and within one tick's jerk of the last commanded
        acceleration (the acceleration limits alone where the two disagree)."""
        s_new = self.s + x0 * self.dt
        gain = 2.0 * s_new * self.dt * qdd + qd  # d acceleration / d s' at x0
        base = s_new**2 * qdd + x0 * qd - gain * x0
        prev = self.s**2 * qdd + self.s_dot * qd if self._acc is None else self._acc
        return self._limited(base, gain, prev)

    def _limited(
        self, base: np.ndarray, gain: np.ndarray, prev: np.ndarray
    ) -> tuple[float, float]:
        """The ``s'`` with ``base + gain s'`` (rad/s^2, per joint) within the acceleration
        limits and within one tick's jerk of ``prev`` (the acceleration limits alone where the
        two disagree)."""
        acc = self._interval(-self.acc_lim - base, self.acc_lim - base, gain)
        step = self.jerk_lim * self.dt
        jerk = self._interval(prev - step - base, prev + step - base, gain)
        lo, hi = max(acc[0], jerk[0]), min(acc[1], jerk[1])
        return (lo, hi) if lo <= hi else acc

    def _sample_bounds(
        self, q: np.ndarray, advance: Callable[[float], np.ndarray], x0: float
    ) -> tuple[float, float]:
        """The override rates ``s'`` (1/s) keeping the executed samples' second difference
        ``(q_{k+1} - 2 q_k + q_{k-1}) / dt^2`` within the acceleration limits and within one
        tick's jerk of the last one (the acceleration limits alone where the two disagree),
        ``q_{k+1} = advance(s + s' dt)`` linear in ``s'`` about ``x0``."""
        dt = self.dt
        dq = np.zeros_like(q) if self._dq is None else self._dq
        prev = np.zeros_like(q) if self._a_fd is None else self._a_fd
        x = self.s + x0 * dt
        eps = 1e-4
        p0, p1 = advance(x), advance(x + eps)
        a0 = (p0 - q - dq) / dt**2
        gain = (p1 - p0) / eps / dt  # d a / d s'
        return self._limited(a0 - gain * x0, gain, prev)

    def step(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        qdd: np.ndarray,
        human: np.ndarray | None,
        ahead: tuple[np.ndarray, np.ndarray] | None = None,
        advance: Callable[[float], np.ndarray] | None = None,
        leaving: bool = False,
        later: bool = False,
    ) -> MonitorTick:
        """One tick at path state ``q``, ``qd = q'``, ``qdd = q''`` (``[6]``, rad, per unit
        of the motion's own time) among the tracked ``human [N, 7]`` (None: nobody seen):
        the new override and the stop decision. ``ahead``: ``(q, q')`` of the path
        ``monitor.lookahead_s`` further on at the current override; the override allowed
        there bounds this tick's too (the override cannot fall at once). ``advance``: the
        path's position ``[6]`` once the playhead moves on by ``x`` ticks at override 1 (the
        next executed sample at override ``x``): the limits then hold for the executed
        samples' finite differences (servo streams of positions), else for the scaled
        analytic acceleration ``s^2 q'' + s' q'``."""
        cfg = self.cfg
        ex = self.ex
        if human is None or len(human) == 0:
            s_max, d, sp, v_h, v_r = 1.0, np.inf, 0.0, 0.0, 0.0
        else:
            hum = np.asarray(human, float)
            vel = self.observe(hum)
            fall = self.fall(np.asarray(qd, float), np.asarray(qdd, float))
            ex = self.stopping(fall)
            leave = None  # at rest on the path: the way it leaves (the next sample at 1)
            if float(np.max(np.abs(qd))) < 1e-9:
                leave = qdd if advance is None else advance(1.0) - np.asarray(q, float)
            s_max, d, sp, v_h, v_r = self.allowed(q, qd, hum, vel, fall, leave, ex, leaving)
            if later and leave is not None and float(np.max(np.abs(leave))) <= 1e-12:
                # ``later``: the stream moves after this point: resting over the next sample
                # (a motion that starts later), the playhead crosses it without the robot
                # moving, whoever is near (it used to hold it before a way out for ever)
                s_max = 1.0
            elif ahead is not None:
                allowed_ahead = self.allowed(
                    ahead[0], ahead[1], hum, vel, fall, leave, ex, leaving
                )
                s_max = min(s_max, allowed_ahead[0])
        if self.stopped and s_max >= cfg.resume_override:
            self.stopped = False
        elif not self.stopped and s_max <= cfg.stop_override:
            self.stopped = True
        target = 0.0 if self.stopped else s_max
        want = (target - self.s) / self.dt
        want = min(want, cfg.resume_rate)
        # approach the target with s' -> 0 from either side (no acceleration step where it
        # is reached): the override's second derivative is at most half the jerk over |q'|
        s_ddot = self._override_accel(np.asarray(qd, float))
        want = max(want, -self._landing(s_ddot, self.s - target))
        want = min(want, self._landing(s_ddot, target - self.s))
        qd, qdd = np.asarray(qd, float), np.asarray(qdd, float)
        s_dot = self.s_dot
        for _ in range(2):  # the bounds linear about the last rate, then about the new one
            if advance is None:
                lo, hi = self._rate_bounds(qd, qdd, s_dot)
            else:
                lo, hi = self._sample_bounds(np.asarray(q, float), advance, s_dot)
            s_dot = float(np.clip(want, lo, hi))
        s_new = float(np.clip(self.s + s_dot * self.dt, 0.0, 1.0))
        s_dot = (s_new - self.s) / self.dt
        if advance is not None:
            nxt = advance(s_new) - np.asarray(q, float)
            prev = np.zeros_like(nxt) if self._dq is None else self._dq
            self._a_fd, self._dq = (nxt - prev) / self.dt**2, nxt
        self.s, self.s_dot = s_new, s_dot
        self._acc = s_new**2 * np.asarray(qdd, float) + s_dot * np.asarray(qd, float)
        sp = float(protective_distance(v_h, v_r * s_new, ex)) if np.isfinite(d) else 0.0
        return MonitorTick(
            s_new, s_dot, self.stopped, s_max, d, sp, v_h, v_r * s_new, ex.stopping_time
        )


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

        def advance(x: float, tau: float = tau) -> np.ndarray:
            return _hermite(motion, min(end, tau + x * dt))[0]

        tick = monitor.step(q, qd, qdd, human_at(t), ahead=(qa, va), advance=advance)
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
