"""The time law: a checked joint path re-timed to run on the robot.

TOPP-RA (``toppra``: time-optimal path parameterization by reachability analysis) gives the
fastest timing of the path within the per-joint velocity and acceleration limits
(``execution.*``), at rest at both ends, optionally under the speed-and-separation bound of
:mod:`hatraj.execution.separation` as a path-dependent velocity constraint. TOPP-RA has no
jerk limit: its path acceleration is piecewise constant, a step at every gridpoint. With
``execution.jerk_filter`` the path parameter ``s(t)`` is then averaged over a moving window
of ``w = max_i 2 a_i / j_i`` seconds (the time the jerk limit takes to reverse the full
acceleration), in closed form: the acceleration becomes continuous, the jerk of each step is
its height over ``w``, and the motion lasts ``w`` longer (a start at speed: TOPP-RA plans to
``w / 2`` times that speed short of the end, which the average reaches). Either way the
motion, sampled at the controller period, is stretched uniformly in time by ``k >= 1``
until velocity, acceleration and the finite-difference jerk at that period are all within
their limits (a stretch by ``k`` divides them by ``k``, ``k^2`` and ``k^3``; unfiltered,
TOPP-RA's steps fall within one period whatever ``k`` and their jerk shrinks as ``k^2`` only:
the stretch slowed every motion about 2x). The geometric path is a cubic spline through the
waypoints, parameterized by joint-space arc length; :func:`path_deviation` measures how far
the executed positions leave the checked polyline, and the planner checks them with the
strict verdict.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
from typing import Any

import numpy as np

from hatraj.core.config import ExecutionConfig
from hatraj.execution.separation import SeparationProfile
from hatraj.robot.capsules import REASONS
from hatraj.robot.ur5 import DOF

__all__ = [
    "Motion",
    "TimeLawError",
    "executed_valid",
    "path_deviation",
    "time_law",
    "timed_motion",
]

_STRETCH_ROUNDS = 12  # uniform time stretches tried (each at least the worst limit ratio)


class TimeLawError(RuntimeError):
    """The path cannot be time-parameterized (TOPP-RA found no feasible profile)."""


@dataclasses.dataclass
class Motion:
    """A timed motion sampled at the controller period: ``time_from_start [N]`` (s),
    ``positions``, ``velocities``, ``accelerations`` ``[N, 6]`` (rad, rad/s, rad/s^2)."""

    time_from_start: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    limits: dict[str, list[float]]
    rate_hz: float
    stretch: float  # uniform time stretch applied after TOPP-RA (>= 1; the jerk limit)
    separation_bounded: bool  # the speed-and-separation bound was a constraint

    @property
    def duration(self) -> float:
        return float(self.time_from_start[-1]) if len(self.time_from_start) else 0.0

    @property
    def jerks(self) -> np.ndarray:
        """Finite-difference jerk ``[N - 1, 6]`` (rad/s^3) at the controller period."""
        if len(self.accelerations) < 2:
            return np.zeros((0, DOF))
        return np.diff(self.accelerations, axis=0) * self.rate_hz

    def peak_ratios(self) -> dict[str, float]:
        """Largest |value| / limit over the motion, per quantity (<= 1: within limits)."""
        out = {}
        for key, arr in (
            ("velocity", self.velocities),
            ("acceleration", self.accelerations),
            ("jerk", self.jerks),
        ):
            lim = np.asarray(self.limits[key])
            out[key] = float((np.abs(arr) / lim).max()) if len(arr) else 0.0
        return out

    def to_json(self) -> dict[str, Any]:
        return {
            "time_from_start": self.time_from_start.tolist(),
            "positions": self.positions.tolist(),
            "velocities": self.velocities.tolist(),
            "accelerations": self.accelerations.tolist(),
            "limits": self.limits,
            "rate_hz": self.rate_hz,
            "separation": (
                "worst-case bound: the human untracked, approaching at execution.human_speed"
                if self.separation_bounded
                else "robot limits only: to run under an online separation monitor"
            ),
        }


def _arc_parameter(path: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(waypoints [K, 6], s [K])``: repeated waypoints dropped, ``s`` the cumulative
    joint-space length (rad), strictly increasing."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-9])
    path = path[keep]
    s = np.concatenate([[0.0], np.cumsum(seg[seg > 1e-9])])
    return path, s


def _at_rest(q: np.ndarray, cfg: ExecutionConfig, rate: float, sep: bool) -> Motion:
    z = np.zeros((1, DOF))
    return Motion(np.zeros(1), q[None].copy(), z, z.copy(), _limits(cfg), rate, 1.0, sep)


def _limits(cfg: ExecutionConfig) -> dict[str, list[float]]:
    return {
        "velocity": list(cfg.velocity_limits),
        "acceleration": list(cfg.acceleration_limits),
        "jerk": list(cfg.jerk_limits),
    }


@functools.cache
def _quiet_toppra() -> None:
    """TOPP-RA's log at warnings and above, set once a process (its ``setup_logging`` adds a
    console handler at every call: called per motion, each warning was printed once per
    motion timed so far)."""
    import toppra as ta

    ta.setup_logging("WARNING")


@functools.cache
def _joint_constraint(kind: str, limits: tuple[float, ...]):
    """TOPP-RA's constant joint ``velocity`` or ``acceleration`` constraint at the symmetric
    ``limits`` (rad/s, rad/s^2), made once per limits (stateless; making one formats its
    limits into a description, ~1 ms)."""
    import toppra.constraint as constraint

    lim = np.asarray(limits, float)
    bounds = np.stack([-lim, lim], 1)
    if kind == "velocity":
        return constraint.JointVelocityConstraint(bounds)
    return constraint.JointAccelerationConstraint(bounds)


def time_law(
    path: np.ndarray,
    cfg: ExecutionConfig,
    rate_hz: float | None = None,
    separation: SeparationProfile | None = None,
    start_velocity: np.ndarray | None = None,
) -> Motion:
    """The motion of ``path [T, 6]`` (rad) sampled at ``rate_hz`` (default
    ``execution.rate_hz``), within ``execution``'s limits, at rest at both ends, starting
    exactly at ``path[0]``; ``separation``: the path's :class:`SeparationProfile`, a
    constraint when ``execution.separation``. ``start_velocity [6]`` (rad/s, a robot
    already moving): the motion starts with its component along the path's tangent where
    TOPP-RA finds that feasible (else at rest; the jerk stretch divides it too), for a
    junction (:mod:`hatraj.execution.junction`) to blend the rest."""
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or path.shape[1] != DOF or len(path) < 2:
        raise ValueError(f"path must be [T >= 2, {DOF}], got {path.shape}")
    rate = float(cfg.rate_hz if rate_hz is None else rate_hz)
    if rate <= 0:
        raise ValueError(f"rate_hz must be > 0, got {rate}")
    use_sep = separation is not None and cfg.separation
    wp, s = _arc_parameter(path)
    if len(wp) < 2:
        return _at_rest(path[0], cfg, rate, use_sep)
    vlim = np.asarray(cfg.velocity_limits, float)
    # the online layer's headroom (blends, brakes, the monitor's override) kept free
    alim = cfg.acceleration_scaling * np.asarray(cfg.acceleration_limits, float)
    jlim = cfg.acceleration_scaling * np.asarray(cfg.jerk_limits, float)
    _quiet_toppra()
    spline = ta.SplineInterpolator(s, wp)
    acc = _joint_constraint("acceleration", tuple(alim))
    if use_sep:
        sep_s, cap_s = separation.s, separation.max_path_speed(cfg)  # ds/dt bound on arc s

        def bounds(x: np.ndarray) -> np.ndarray:  # [X, 6, 2] joint velocity bounds at s = x
            cap = np.interp(x, sep_s, cap_s)[:, None]
            v = np.minimum(vlim, np.maximum(np.abs(spline(x, 1)) * cap, 1e-6))
            return np.stack([-v, v], -1)

        def vel_constraint(grid: np.ndarray):
            on_grid = bounds(grid)  # TOPP-RA asks at its gridpoints: tabulated once

            def vfun(x: float) -> np.ndarray:
                i = round(float(x) / grid[-1] * (len(grid) - 1))
                if 0 <= i < len(grid) and abs(grid[i] - x) <= 1e-12 * max(1.0, grid[-1]):
                    return on_grid[i]
                return bounds(np.array([x]))[0]

            return constraint.JointVelocityConstraintVarying(vfun)
    else:
        fixed = _joint_constraint("velocity", tuple(vlim))

        def vel_constraint(grid: np.ndarray):
            return fixed

    sd0 = 0.0
    if start_velocity is not None:
        tangent = spline(np.array([0.0]), 1)[0]
        sd0 = max(0.0, float(np.dot(start_velocity, tangent)) / max(tangent @ tangent, 1e-12))
    window = float(np.max(2.0 * alim / jlim)) if cfg.jerk_filter else 0.0

    def solve(v0: float) -> tuple[np.ndarray, np.ndarray | None]:
        # filtered, a start at speed v0 ends w v0 / 2 further than TOPP-RA's profile
        end = s[-1] - 0.5 * window * v0
        grid = np.linspace(0.0, end, cfg.gridpoints) if end > 0.5 * s[-1] else None
        if grid is None:
            return np.linspace(0.0, s[-1], cfg.gridpoints), None
        inst = algo.TOPPRA(
            [vel_constraint(grid), acc], _Prefix(spline, end), gridpoints=grid,
            solver_wrapper="seidel", parametrizer="ParametrizeConstAccel",
        )  # fmt: skip
        if v0 == 0.0:
            return grid, inst.compute_parameterization(0.0, 0.0)[1]
        quiet = logging.getLogger("toppra")  # an infeasible start speed is expected here
        level = quiet.level  # (then from rest): no warning
        quiet.setLevel(logging.ERROR)
        try:
            return grid, inst.compute_parameterization(v0, 0.0)[1]
        finally:
            quiet.setLevel(level)

    sd = None
    if sd0 > 0.0:
        grid, sd = solve(sd0)
    if sd is None or not np.all(np.isfinite(sd)):
        sd0 = 0.0
        grid, sd = solve(0.0)
    if sd is None or not np.all(np.isfinite(sd)):
        raise TimeLawError("TOPP-RA found no feasible time parameterization of the path")
    jt: _ConstAccel = _ConstAccel(spline, grid, np.maximum(sd, 0.0))
    if window > 0.0:
        jt = _WindowAverage(jt, window, sd0, s[-1])
    period = 1.0 / rate
    dur = float(jt.duration)
    k = 1.0
    for _ in range(_STRETCH_ROUNDS):  # stretch until every sampled limit holds (k grows)
        n = max(2, math.ceil(k * dur / period - 1e-9) + 1)
        k = max(k, (n - 1) * period / dur)  # whole controller periods
        t = np.arange(n) * period
        u = np.minimum(t / k, dur)
        qd, qdd = jt(u, 1) / k, jt(u, 2) / k**2
        qd[-1] = qdd[-1] = 0.0
        if sd0 == 0.0:
            qd[0] = qdd[0] = 0.0
        j = np.diff(qdd, axis=0) / period
        r = max(
            1.0,
            float((np.abs(qd) / vlim).max()),
            math.sqrt(float((np.abs(qdd) / alim).max())),
            # filtered, the jerk is continuous and shrinks as 1 / k^3; unfiltered, an
            # acceleration step of TOPP-RA falls within one period whatever k: its
            # finite-difference jerk shrinks as 1 / k^2
            float((np.abs(j) / jlim).max()) ** (1.0 / 3.0 if window > 0.0 else 0.5),
        )
        if r <= 1.0 + 1e-9:
            break
        k *= r * (1 + 1e-6)
    else:
        raise TimeLawError(f"the limits still fail after a time stretch of {k:.2f}")
    q = jt(u)
    q[0], q[-1] = path[0], path[-1]
    return Motion(t, q, qd, qdd, _limits(cfg), rate, float(k), use_sep)


class _Prefix:
    """The geometric path ``path`` on ``[0, end]`` only (TOPP-RA's gridpoints span the path
    interval): the same spline, a shorter interval."""

    def __init__(self, path, end: float) -> None:
        self.path, self.end = path, float(end)
        self.dof = path.dof

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([0.0, self.end])

    @property
    def waypoints(self):
        return None

    def __call__(self, x, order: int = 0) -> np.ndarray:
        return self.path(x, order)


class _ConstAccel:
    """The trajectory of a path under TOPP-RA's parameterization: path velocity ``sd`` at the
    gridpoints, constant path acceleration between them (toppra's ``ParametrizeConstAccel``,
    evaluated vectorized)."""

    def __init__(self, path, grid: np.ndarray, sd: np.ndarray) -> None:
        self.path, self.s, self.v = path, grid, sd
        ds = np.diff(grid)
        self.u = 0.5 * (sd[1:] ** 2 - sd[:-1] ** 2) / ds  # path acceleration per interval
        self.t = np.concatenate([[0.0], np.cumsum(2.0 * ds / np.maximum(sd[:-1] + sd[1:], 1e-12))])
        self.duration = float(self.t[-1])

    def __call__(self, t: np.ndarray, order: int = 0) -> np.ndarray:
        """Joint positions / velocities / accelerations ``[len(t), 6]`` at times ``t``."""
        i = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.u) - 1)
        dt = t - self.t[i]
        u = self.u[i]
        v = self.v[i] + dt * u
        s = np.clip(self.s[i] + dt * self.v[i] + 0.5 * dt**2 * u, self.s[0], self.s[-1])
        if order == 0:
            return self.path(s)
        if order == 1:
            return self.path(s, 1) * v[:, None]
        return self.path(s, 2) * (v**2)[:, None] + self.path(s, 1) * u[:, None]


class _WindowAverage:
    """A path-parameter profile ``s(t)`` averaged over the window ``[t - w, t]``:
    ``s_w(t) = d + (1/w) int s``, ``s_w' = (s(t) - s(t - w)) / w``, ``s_w'' = (s'(t) - s'(t -
    w)) / w`` (closed form from the base profile's antiderivative), before ``t = 0`` the base
    moving at its start speed ``v0``, after its end at rest; ``d = w v0 / 2`` keeps
    ``s_w(0) = 0``. Its acceleration is continuous, the motion ``w`` longer."""

    def __init__(self, base: _ConstAccel, window: float, v0: float, length: float) -> None:
        self.base, self.w, self.v0, self.length = base, float(window), float(v0), float(length)
        self.path = base.path
        self.offset = 0.5 * self.w * self.v0
        self.duration = base.duration + self.w
        b = base
        dt = np.diff(b.t)  # the integral of s over each constant-acceleration interval
        full = b.s[:-1] * dt + 0.5 * b.v[:-1] * dt**2 + b.u * dt**3 / 6.0
        self.S = np.concatenate([[0.0], np.cumsum(full)])

    def _base(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The base profile's ``(s, s', int_0^t s)`` at ``t`` (any real times)."""
        b = self.base
        i = np.clip(np.searchsorted(b.t, t, side="right") - 1, 0, len(b.u) - 1)
        tc = np.clip(t, 0.0, b.duration)
        dt = tc - b.t[i]
        u, v0, s0 = b.u[i], b.v[i], b.s[i]
        s = s0 + dt * v0 + 0.5 * dt**2 * u
        v = v0 + dt * u
        S = self.S[i] + s0 * dt + 0.5 * v0 * dt**2 + u * dt**3 / 6.0
        end = b.s[-1]
        before, after = t < 0.0, t > b.duration
        s = np.where(before, self.v0 * t, np.where(after, end, s))
        v = np.where(before, self.v0, np.where(after, 0.0, v))
        S = np.where(before, 0.5 * self.v0 * t**2, S + np.where(after, end * (t - b.duration), 0))
        return s, v, S

    def __call__(self, t: np.ndarray, order: int = 0) -> np.ndarray:
        """Joint positions / velocities / accelerations ``[len(t), 6]`` at times ``t``."""
        t = np.asarray(t, dtype=float)
        s1, v1, S1 = self._base(t)
        s0, v0, S0 = self._base(t - self.w)
        s = np.clip(self.offset + (S1 - S0) / self.w, 0.0, self.length)
        if order == 0:
            return self.path(s)
        sd = (s1 - s0) / self.w
        if order == 1:
            return self.path(s, 1) * sd[:, None]
        sdd = (v1 - v0) / self.w
        return self.path(s, 2) * (sd**2)[:, None] + self.path(s, 1) * sdd[:, None]


def path_deviation(motion: Motion, path: np.ndarray) -> float:
    """Largest joint-space distance (rad, max norm) from a motion sample to the polyline
    ``path [T, 6]`` (the densely checked geometry)."""
    a, b = path[:-1], path[1:]
    d = b - a
    dd = np.maximum((d * d).sum(-1), 1e-18)
    worst = 0.0
    for q in motion.positions:
        t = np.clip(((q - a) * d).sum(-1) / dd, 0.0, 1.0)
        diff = np.abs(a + t[:, None] * d - q).max(-1)
        worst = max(worst, float(diff.min()))
    return worst


def timed_motion(
    collision,
    path: np.ndarray,
    obstacles: np.ndarray | None,
    cfg: ExecutionConfig,
    rate_hz: float | None = None,
    start_velocity: np.ndarray | None = None,
) -> tuple[Motion | None, str]:
    """The motion a robot runs for the checked ``path [T, 6]``: :func:`time_law` with the
    speed-and-separation bound (when ``execution.separation``), its executed positions
    checked by the strict verdict of ``collision`` among ``obstacles [N, 7]``. A motion
    whose spline leaves the checked path's clearance (at a corner of a polyline) or the joint
    limits is timed again on the path densified at ``collision.resolution`` (a spline that
    hugs it); the reason names which.
    ``start_velocity``: as :func:`time_law`'s. Returns ``(motion, "")`` or ``(None, reason)``."""
    from hatraj.execution.separation import separation_profile

    why = ""
    for p in (path, collision.densify(np.asarray(path, float)[None])[0]):
        sep = separation_profile(collision, p, obstacles) if cfg.separation else None
        try:
            m = time_law(p, cfg, rate_hz, sep, start_velocity)
        except TimeLawError as exc:
            why = str(exc)
            continue
        r = _executed_reason(collision, m, obstacles)
        if r < 0:
            return m, ""
        if REASONS[r] == "joint_limits":  # the spline overshoots a waypoint on a limit
            why = "the timed motion leaves the joint limits"
        else:
            why = "the timed motion leaves the checked path's clearance"
    return None, why


def _executed_reason(collision, m: Motion, obstacles: np.ndarray | None) -> int:
    """The strict verdict on ``m``'s executed positions: -1 (valid) or an index into
    :data:`hatraj.robot.capsules.REASONS` (see :func:`executed_valid`)."""
    q = m.positions
    return int(collision.trajectories_verdict(q[None], obstacles, first=False)[0])


def executed_valid(collision, m: Motion, obstacles: np.ndarray | None) -> bool:
    """The strict verdict on every executed position (the samples at the controller rate,
    and the segments between them densified at ``collision.resolution``)."""
    return _executed_reason(collision, m, obstacles) < 0
