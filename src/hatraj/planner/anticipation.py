"""Anticipating the handover: where a reaching hand's goal will come to rest.

A goal that rides on a reaching hand is often out of reach while the hand travels (the arm
hangs low at the start of a reach: no IK solution clears the table), so a replan toward the
goal *at* ``t`` waits for most of the reach, and the robot's whole motion starts only as the
hand arrives. Human reaching follows the minimum-jerk profile (Flash & Hogan 1985): a
straight path ``p(t) = p0 + (pf - p0) s((t - t0) / D)`` with
``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5``. :func:`fit_minimum_jerk` fits it to the goal's
observed history (``t0``, ``D`` by a grid then least squares; ``p0``, ``pf`` in closed form
for each), and :func:`anticipated_goal` returns the fitted end pose ``pf`` (the rotation
carried along the same phase) once the fit is trusted: the reach is under way (its phase
``(t - t0) / D`` at least ``follow.anticipation_min_phase``) and the fit explains the history
(RMS residual at most ``follow.anticipation_residual_m``). Otherwise, and once the fitted
reach has ended, the goal at ``t`` as seen. Nothing after ``t`` is read.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.optimize import least_squares

from hatraj.core.config import FollowConfig
from hatraj.data.human_motion import exp3
from hatraj.data.moving import minimum_jerk
from hatraj.data.scene import Scene
from hatraj.robot.kinematics import log3

__all__ = [
    "Anticipation",
    "MinimumJerkFit",
    "anticipated_goal",
    "fit_minimum_jerk",
    "reach_capsules",
]

_GRID = 24  # grid points per fitted parameter (onset, duration) before least squares


@dataclasses.dataclass(frozen=True)
class MinimumJerkFit:
    """A straight minimum-jerk reach fitted to samples: onset ``t0`` (s), duration ``D``
    (s), start ``p0 [3]`` and end ``pf [3]`` (m), RMS residual (m)."""

    t0: float
    duration: float
    p0: np.ndarray
    pf: np.ndarray
    rms: float

    def phase(self, t):
        """``(t - t0) / D`` (s, scalar or array): 0 at the onset, 1 at the end."""
        return (t - self.t0) / self.duration


@dataclasses.dataclass(frozen=True)
class Anticipation:
    """The goal a replan aims at: ``position [3]`` (m), ``rotation [3, 3]``; ``predicted``:
    the fitted end of the reach (else the goal at ``t`` as seen), ``phase`` and ``rms`` of
    the fit (nan without one)."""

    position: np.ndarray
    rotation: np.ndarray
    predicted: bool
    phase: float = math.nan
    rms: float = math.nan
    fit: MinimumJerkFit | None = None  # the trusted fit (None: no prediction)
    times: np.ndarray | None = None  # [n] s: the history it was fitted to


def _endpoints(s: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For phases ``s [G, n]`` and samples ``p [n, 3]``: the least-squares ``p0 [G, 3]``,
    ``pf [G, 3]`` of ``p ~ (1 - s) p0 + s pf`` and the residual sums of squares ``[G]``."""
    a = 1.0 - s
    a11, a12, a22 = (a * a).sum(1), (a * s).sum(1), (s * s).sum(1)
    b1, b2 = a @ p, s @ p
    det = a11 * a22 - a12 * a12
    ok = det > 1e-9 * np.maximum(a11 * a22, 1e-12)
    det = np.where(ok, det, 1.0)
    p0 = (a22[:, None] * b1 - a12[:, None] * b2) / det[:, None]
    pf = (a11[:, None] * b2 - a12[:, None] * b1) / det[:, None]
    mean = p.mean(0)
    p0 = np.where(ok[:, None], p0, mean)  # no motion in the window: a still point
    pf = np.where(ok[:, None], pf, mean)
    fit = a[:, :, None] * p0[:, None] + s[:, :, None] * pf[:, None]
    return p0, pf, ((fit - p[None]) ** 2).sum((1, 2))


def fit_minimum_jerk(
    times: np.ndarray, positions: np.ndarray, duration_s: tuple[float, float]
) -> MinimumJerkFit:
    """The straight minimum-jerk reach (module doc) closest to ``positions [n, 3]`` (m) at
    ``times [n]`` (s, increasing), its duration within ``duration_s`` (s) and its onset
    no later than the last sample."""
    times = np.asarray(times, float)
    p = np.asarray(positions, float)
    if times.ndim != 1 or p.shape != (len(times), 3) or len(times) < 3:
        raise ValueError(f"need times [n] and positions [n, 3], n >= 3; got {p.shape}")
    d_lo, d_hi = duration_s
    t_last = float(times[-1])
    durations = np.geomspace(d_lo, d_hi, _GRID)
    onsets = np.linspace(float(times[0]) - d_hi, t_last, _GRID)
    t0, dd = (x.ravel() for x in np.meshgrid(onsets, durations))
    s = minimum_jerk((times[None] - t0[:, None]) / dd[:, None])
    _, _, sse = _endpoints(s, p)
    g = int(np.argmin(sse))

    def residual(x: np.ndarray) -> np.ndarray:
        sx = minimum_jerk((times - x[0]) / x[1])[None]
        p0, pf, _ = _endpoints(sx, p)
        return ((1.0 - sx[0])[:, None] * p0 + sx[0][:, None] * pf - p).ravel()

    lo = [float(times[0]) - d_hi, d_lo]
    hi = [t_last, d_hi]
    x0 = np.clip([t0[g], dd[g]], np.nextafter(lo, hi), np.nextafter(hi, lo))
    x = least_squares(residual, x0, bounds=(lo, hi), x_scale=[0.1, 0.1]).x
    sx = minimum_jerk((times - x[0]) / x[1])[None]
    p0, pf, sse = _endpoints(sx, p)
    rms = math.sqrt(float(sse[0]) / len(times))
    return MinimumJerkFit(float(x[0]), float(x[1]), p0[0], pf[0], rms)


def anticipated_goal(scene: Scene, t: float, cfg: FollowConfig) -> Anticipation:
    """The goal a replan at ``t`` (s) aims at (module doc): the goal's history is read at
    ``follow.anticipation_rate_hz`` over the last ``follow.anticipation_window_s`` (from
    t = 0, the loop's start); ``follow.anticipation: none`` or a static goal: the goal at
    ``t``."""
    here = scene.at(t)
    now = Anticipation(here.goal_position, here.goal_rotation, False)
    motion = scene.goal_motion
    if cfg.anticipation == "none" or motion is None or len(motion.t) < 2:
        return now
    dt = 1.0 / cfg.anticipation_rate_hz
    k = math.floor(min(cfg.anticipation_window_s, max(t, 0.0)) / dt + 1e-9)
    if k < 2:
        return now
    times = t - dt * np.arange(k, -1, -1)
    poses = [motion.at(float(x)) for x in times]
    p = np.stack([x[0] for x in poses])
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / dt
    if speed.max() < cfg.anticipation_min_speed:  # the goal has not moved: nothing to predict
        return now
    fit = fit_minimum_jerk(times, p, cfg.anticipation_duration_s)
    phase = fit.phase(t)
    if phase >= 1.0 or phase < cfg.anticipation_min_phase:
        return dataclasses.replace(now, phase=phase, rms=fit.rms)
    if fit.rms > cfg.anticipation_residual_m:
        return dataclasses.replace(now, phase=phase, rms=fit.rms)
    # the rotation along the same phase: the geodesic from the oldest sample through now
    s_old = float(minimum_jerk(fit.phase(float(times[0]))))
    s_now = float(minimum_jerk(phase))
    rot = here.goal_rotation
    if s_now - s_old > 1e-6:
        r_old = poses[0][1]
        turn = log3(r_old.T @ here.goal_rotation) * ((1.0 - s_old) / (s_now - s_old))
        rot = r_old @ exp3(turn)
    return Anticipation(fit.pf, rot, True, phase, fit.rms, fit, times)


def reach_capsules(
    scene: Scene, t: float, goal: Anticipation, horizon_s: float, samples: int
) -> np.ndarray | None:
    """The human's capsules ``[samples * n, 7]`` swept from ``t`` over ``horizon_s`` along the
    fitted reach of ``goal`` (the same onset and duration; each capsule end's start and end
    fitted to its history in closed form, the sweep anchored at the capsules seen at ``t``):
    they slow down with the hand where a constant-velocity sweep runs past the reach's end.
    None without a trusted fit or a moving human."""
    if goal.fit is None or goal.times is None or scene.human_motion is None:
        return None
    fit = goal.fit
    hist = scene.human_motion.at_times(goal.times)  # [n, c, 7]
    flat = hist.reshape(len(goal.times), -1)
    sx = minimum_jerk(fit.phase(goal.times))
    a = 1.0 - sx
    design = np.stack([a, sx], axis=1)  # [n, 2]
    (c0, cf), *_ = np.linalg.lstsq(design, flat, rcond=None)
    travel = (cf - c0).reshape(hist.shape[1:])
    travel[:, 6] = 0.0  # radii do not grow
    now = scene.at(t).capsules
    s_now = float(minimum_jerk(fit.phase(t)))
    taus = np.linspace(0.0, horizon_s, samples)
    steps = minimum_jerk(fit.phase(t + taus)) - s_now
    return np.concatenate([now + d * travel for d in steps])
