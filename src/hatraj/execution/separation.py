"""Speed and separation monitoring (ISO/TS 15066) along a joint path.

The protective separation distance is ``S_p = S_h + S_r + S_s + C + Z_d + Z_r`` with the
human's approach ``S_h = v_h (T_r + T_s)`` (``execution.human_speed``, ISO 13855's 2.0 m/s
for a hand), the robot's reaction travel ``S_r = v_r T_r`` and its stopping distance
``S_s = v_r T_s / 2`` (constant deceleration), the intrusion ``C`` and the position
uncertainties ``Z``. The robot may move at ``v_r`` while the separation ``d >= S_p``:

    v_r <= (d - v_h (T_r + T_s) - C - Z) / (T_r + T_s / 2)

Within about ``v_h (T_r + T_s)`` of a person that bound is zero, and a handover could not
finish; ``execution.collaborative_speed`` is the speed always allowed there (ISO 10218's
reduced speed), so the motion slows to it rather than stalling. ``v_r`` is bounded for every
robot capsule endpoint (the fastest point of the arm, a conservative stand-in for the speed
toward the human).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hatraj.core.config import ExecutionConfig
from hatraj.robot.collision import CollisionModel

__all__ = ["SeparationProfile", "allowed_speed", "separation_profile"]


@dataclasses.dataclass
class SeparationProfile:
    """Along a path of ``T`` waypoints at joint arc length ``s [T]`` (rad, the time law's
    path parameter): the separation ``distance [T]`` (m, robot capsules to the human's) and
    ``point_speed [T]`` (m/rad: the fastest capsule endpoint's ``|dp/ds|``)."""

    s: np.ndarray
    distance: np.ndarray
    point_speed: np.ndarray

    def max_path_speed(self, cfg: ExecutionConfig, strict: bool = False) -> np.ndarray:
        """``ds/dt`` bound ``[T]`` that keeps every point within :func:`allowed_speed`."""
        v = allowed_speed(self.distance, cfg, strict)
        return v / np.maximum(self.point_speed, 1e-9)


def allowed_speed(distance: np.ndarray, cfg: ExecutionConfig, strict: bool = False) -> np.ndarray:
    """Robot point speed (m/s) allowed at separation ``distance`` (m); ``strict`` drops the
    collaborative floor (the plain SSM bound)."""
    tr, ts = cfg.reaction_time, cfg.stopping_time
    budget = np.asarray(distance) - cfg.human_speed * (tr + ts) - cfg.intrusion - cfg.uncertainty
    v = np.maximum(budget, 0.0) / max(tr + 0.5 * ts, 1e-9)
    return v if strict else np.maximum(v, cfg.collaborative_speed)


def separation_profile(
    collision: CollisionModel, path: np.ndarray, obstacles: np.ndarray | None
) -> SeparationProfile:
    """:class:`SeparationProfile` of ``path [T, 6]`` (rad) among the human's capsules
    ``obstacles [N, 7]`` (none: infinite separation)."""
    path = np.asarray(path, float)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    s = s + 1e-9 * np.arange(len(s))  # strictly increasing where waypoints repeat
    p1, p2 = collision.capsules_world(path)  # [T, C, 3]
    pts = np.concatenate([p1, p2], axis=1)
    ds = np.gradient(s) if len(s) > 1 else np.ones(1)
    dp = np.gradient(pts, axis=0) if len(s) > 1 else np.zeros_like(pts)
    speed = (np.linalg.norm(dp, axis=-1) / np.maximum(ds, 1e-12)[:, None]).max(-1)
    if obstacles is None or len(obstacles) == 0:
        dist = np.full(len(path), np.inf)
    else:  # every robot capsule to every human capsule (compiled; fine pairs everywhere)
        env = collision.fast.distances(path, np.asarray(obstacles, float), 10.0)[0]
        dist = env.reshape(len(path), -1).min(-1)
    return SeparationProfile(np.asarray(s, float), np.asarray(dist, float), speed)
