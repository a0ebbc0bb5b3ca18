"""A moving human and the goal attached to its hand: keyframes interpolated in time.

Scene JSON keys (see README, "Moving scenes")::

    "human_motion": {"t": [k floats, s],
                     "capsules": [k lists of n {"name", "p1", "p2", "radius"}]},
    "goal_motion": {"t": [k floats, s], "position": [k][3] m, "rotation": [k][3][3]}

Times strictly increasing; the same capsule names, in the same order, at every keyframe.
Between keyframes capsule ends and radii and the goal position are interpolated linearly,
the goal rotation by slerp (constant angular velocity: linear on SO(3)); before the first
and after the last keyframe the motion holds. ``k = 1`` is a static scene.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from hatraj.robot.kinematics import log3

__all__ = ["GoalMotion", "HumanMotion", "exp3"]


def _bracket(t_keys: np.ndarray, t: float) -> tuple[int, int, float]:
    """Keyframes ``i, j`` around time ``t`` (s) and the fraction ``w`` from ``i`` to ``j``."""
    if len(t_keys) == 1 or t <= t_keys[0]:
        return 0, 0, 0.0
    if t >= t_keys[-1]:
        n = len(t_keys) - 1
        return n, n, 0.0
    j = int(np.searchsorted(t_keys, t, side="right"))
    i = j - 1
    return i, j, float((t - t_keys[i]) / (t_keys[j] - t_keys[i]))


def exp3(w: np.ndarray) -> np.ndarray:
    """Rotation matrix ``[3, 3]`` of the rotation vector ``w [3]`` (rad; Rodrigues)."""
    theta = float(np.linalg.norm(w))
    if theta < 1e-12:
        return np.eye(3)
    k = w / theta
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(theta) * K + (1.0 - math.cos(theta)) * (K @ K)


@dataclasses.dataclass(frozen=True)
class HumanMotion:
    """Capsules over time: ``t [k]`` (s, strictly increasing), ``capsules [k, n, 7]``
    (``[p1, p2, radius]`` m per capsule and keyframe), ``names [n]``."""

    t: np.ndarray
    capsules: np.ndarray
    names: tuple[str, ...]

    def __post_init__(self) -> None:
        assert self.capsules.ndim == 3 and self.capsules.shape[2] == 7
        assert self.capsules.shape[0] == len(self.t) >= 1

    @property
    def start(self) -> float:
        return float(self.t[0])

    @property
    def end(self) -> float:
        return float(self.t[-1])

    def at(self, t: float) -> np.ndarray:
        """Capsules ``[n, 7]`` at time ``t`` (s)."""
        i, j, w = _bracket(self.t, float(t))
        return (1.0 - w) * self.capsules[i] + w * self.capsules[j]

    def at_times(self, t: np.ndarray) -> np.ndarray:
        """Capsules ``[len(t), n, 7]`` at times ``t [m]`` (s)."""
        return np.stack([self.at(float(x)) for x in np.asarray(t, float)])


@dataclasses.dataclass(frozen=True)
class GoalMotion:
    """The goal pose over time: ``t [k]`` (s), ``position [k, 3]`` (m),
    ``rotation [k, 3, 3]``."""

    t: np.ndarray
    position: np.ndarray
    rotation: np.ndarray

    def __post_init__(self) -> None:
        assert self.position.shape == (len(self.t), 3)
        assert self.rotation.shape == (len(self.t), 3, 3)

    @property
    def end(self) -> float:
        return float(self.t[-1])

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Goal position [3] (m) and rotation [3, 3] at time ``t`` (s)."""
        i, j, w = _bracket(self.t, float(t))
        pos = (1.0 - w) * self.position[i] + w * self.position[j]
        if i == j or w == 0.0:
            return pos, self.rotation[i].copy()
        r_i = self.rotation[i]
        return pos, r_i @ exp3(w * log3(r_i.T @ self.rotation[j]))
