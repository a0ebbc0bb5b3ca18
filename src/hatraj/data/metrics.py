"""Trajectory metrics: pure, batched functions over ``q [B, T, 6]`` (rad), numpy or torch.

Definitions (as used in the tables):

- joint jerk: ``mean_t ||Δ³q_t / Δt³||²`` (rad²/s⁶), Δ³ the third forward difference
  ``q_{t+3} - 3 q_{t+2} + 3 q_{t+1} - q_t`` over t = 0..T-4, squared norm over the 6 joints;
- EE jerk: the same on the EE positions (m²/s⁶);
- EE path length: sum of the EE displacement norms between waypoints (m);
- paper success: final EE within ``position_tol`` (m) and ``orientation_tol`` (rad) of the
  goal pose.
"""

from __future__ import annotations

import numpy as np

from hatraj.core.arrays import Array, xp
from hatraj.robot.kinematics import ee_jacobian, forward_kinematics, manipulability, rotation_angle
from hatraj.robot.ur5 import KinematicChain

__all__ = [
    "ee_jerk_ms",
    "ee_path_length",
    "final_manipulability",
    "final_pose_errors",
    "joint_jerk_ms",
    "mean_squared_jerk",
    "select_best",
]


def mean_squared_jerk(x: Array, dt: float) -> Array:
    """``x [B, T, d]`` -> ``[B]``: mean over t of ``||Δ³x_t / Δt³||²``."""
    if x.shape[-2] < 4:
        raise ValueError(f"jerk needs a horizon >= 4, got {x.shape[-2]}")
    d3 = (x[..., 3:, :] - 3 * x[..., 2:-1, :] + 3 * x[..., 1:-2, :] - x[..., :-3, :]) / dt**3
    return (d3 * d3).sum(-1).mean(-1)


def joint_jerk_ms(q: Array, dt: float) -> Array:
    """Mean squared joint jerk (rad²/s⁶) per trajectory ``[B]``."""
    return mean_squared_jerk(q, dt)


def ee_jerk_ms(chain: KinematicChain, q: Array, dt: float) -> Array:
    """Mean squared EE jerk (m²/s⁶) per trajectory ``[B]``."""
    return mean_squared_jerk(forward_kinematics(chain, q).ee_pos, dt)


def ee_path_length(chain: KinematicChain, q: Array) -> Array:
    """EE path length (m) per trajectory ``[B]``."""
    p = forward_kinematics(chain, q).ee_pos
    d = p[..., 1:, :] - p[..., :-1, :]
    return xp(q).sqrt((d * d).sum(-1)).sum(-1)


def final_pose_errors(
    chain: KinematicChain, q: Array, goal_pos: Array, goal_rot: Array
) -> tuple[Array, Array]:
    """Position (m) and orientation (rad) error of the final waypoint, each ``[B]``."""
    fk = forward_kinematics(chain, q[..., -1, :])
    d = fk.ee_pos - goal_pos
    return xp(q).sqrt((d * d).sum(-1)), rotation_angle(fk.ee_rot, goal_rot)


def final_manipulability(chain: KinematicChain, q: Array) -> Array:
    """The paper's ``manipulability`` at the final configuration ``[B]``."""
    return manipulability(ee_jacobian(chain, q[..., -1, :]))


def select_best(passing: np.ndarray, score: np.ndarray) -> int:
    """Index of the passing candidate with the highest score (manipulability), or -1."""
    passing = np.asarray(passing, dtype=bool)
    if not passing.any():
        return -1
    s = np.where(passing, np.asarray(score, dtype=float), -np.inf)
    return int(np.argmax(s))
