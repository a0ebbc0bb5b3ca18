"""Batched forward kinematics, Jacobians and manipulability in numpy or torch.

One implementation serves both: numpy inputs give numpy outputs (fast validity checks),
torch inputs give differentiable torch outputs on the input's device and dtype (guidance,
jerk weights). Shapes: ``q`` is ``[..., 6]`` in rad, any leading shape (``[batch, horizon, 6]``
for trajectories). Positions are metres in the world (URDF root) frame.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hatraj.core.arrays import Array, const, xp
from hatraj.robot.ur5 import DOF, KinematicChain

__all__ = [
    "FK",
    "ee_jacobian",
    "forward_kinematics",
    "joint_turns",
    "log3",
    "manipulability",
    "nearest_turn",
    "pose_error",
    "rotation_angle",
    "translational_jacobian",
    "wrap_to_pi",
]

_I3 = np.eye(3)


@dataclasses.dataclass
class FK:
    """Forward kinematics of ``q [..., 6]``.

    ``joint_rot [..., 7, 3, 3]`` / ``joint_pos [..., 7, 3]``: world frames of the base (index
    0, identity) and of joints 1..6; ``ee_rot [..., 3, 3]`` / ``ee_pos [..., 3]``: EE frame.
    """

    joint_rot: Array
    joint_pos: Array
    ee_rot: Array
    ee_pos: Array


def _check_q(q: Array) -> None:
    if q.ndim < 1 or q.shape[-1] != DOF:
        raise ValueError(f"q must have shape [..., {DOF}], got {tuple(q.shape)}")


def forward_kinematics(chain: KinematicChain, q: Array) -> FK:
    """World frames of every joint and the EE for ``q [..., 6]`` (numpy or torch)."""
    _check_q(q)
    m = xp(q)
    A, B, C, p0 = (const(a, q) for a in (chain.A, chain.B, chain.C, chain.p0))
    s, c1 = m.sin(q), 1.0 - m.cos(q)
    lead = q.shape[:-1]
    R = m.zeros_like(q[..., :1, None]) + const(_I3, q)  # [..., 3, 3]
    p = m.zeros_like(q[..., :3])
    rots, poss = [R], [p]
    for i in range(DOF):
        local = A[i] + s[..., i, None, None] * B[i] + c1[..., i, None, None] * C[i]
        p = p + (R @ p0[i][:, None])[..., 0]
        R = R @ local
        rots.append(R)
        poss.append(p)
    ee_R = R @ const(chain.ee_R, q)
    ee_p = p + (R @ const(chain.ee_p, q)[:, None])[..., 0]
    joint_rot = m.stack(rots, axis=-3)
    joint_pos = m.stack(poss, axis=-2)
    assert joint_rot.shape == (*lead, DOF + 1, 3, 3)
    return FK(joint_rot=joint_rot, joint_pos=joint_pos, ee_rot=ee_R, ee_pos=ee_p)


def _cross(a: Array, b: Array) -> Array:
    m = xp(a)
    return m.stack(
        [
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ],
        axis=-1,
    )


def ee_jacobian(chain: KinematicChain, q: Array, fk: FK | None = None) -> Array:
    """EE Jacobian ``[..., 6, 6]``, LOCAL_WORLD_ALIGNED (rows v then w, world axes)."""
    fk = forward_kinematics(chain, q) if fk is None else fk
    m = xp(q)
    axes = const(chain.axis, q)  # [6, 3]
    z = (fk.joint_rot[..., 1:, :, :] @ axes[..., None])[..., 0]  # [..., 6, 3] world axes
    r = fk.ee_pos[..., None, :] - fk.joint_pos[..., 1:, :]
    Jv = _cross(z, r)  # [..., 6(joints), 3]
    return m.swapaxes(m.concatenate([Jv, z], axis=-1), -1, -2)


def translational_jacobian(chain: KinematicChain, q: Array, fk: FK | None = None) -> Array:
    """EE translational Jacobian ``[..., 3, 6]`` (m/rad)."""
    return ee_jacobian(chain, q, fk)[..., :3, :]


def manipulability(J: Array) -> Array:
    """The paper's ``manipulability`` m = sqrt(det(J J^T)) for ``J [..., 6, 6]`` -> ``[...]``.

    For the square 6x6 Jacobian this equals |det J| (used: stable and differentiable).
    """
    m = xp(J)
    if J.shape[-1] == J.shape[-2]:
        return m.abs(m.linalg.det(J))
    return m.sqrt(m.clip(m.linalg.det(J @ m.swapaxes(J, -1, -2)), 0.0, None))


def wrap_to_pi(q: Array) -> Array:
    """Wrap angles to [-pi, pi)."""
    return (q + np.pi) % (2 * np.pi) - np.pi


def joint_turns(
    q: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    toward: np.ndarray | None = None,
) -> np.ndarray:
    """The configurations ``[k, 6]`` (rad) that put the robot where ``q [6]`` does with one
    joint turned a full circle (+-2 pi) and stay within ``lower`` / ``upper`` ``[6]``: the
    same pose reached from the other side of that joint's range (none with limits +-pi).
    With ``toward [6]``: only the turns that bring that joint nearer to it (the shorter way
    round from ``toward``)."""
    q = np.asarray(q, dtype=float)
    out = []
    for j in range(q.shape[-1]):
        for s in (2 * np.pi, -2 * np.pi):
            t = q.copy()
            t[j] += s
            if not lower[j] <= t[j] <= upper[j]:
                continue
            if toward is None or abs(t[j] - toward[j]) < abs(q[j] - toward[j]):
                out.append(t)
    return np.stack(out) if out else np.zeros((0, q.shape[-1]))


def nearest_turn(
    q: np.ndarray, q_ref: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> np.ndarray:
    """``q [6]`` (rad) with each joint turned by a full circle (+-2 pi, or not) to the value
    nearest ``q_ref [6]`` within ``lower`` / ``upper``: the same pose, each joint reached the
    shorter way round from ``q_ref``."""
    q = np.asarray(q, dtype=float)
    out = q.copy()
    for j in range(q.shape[-1]):
        for t in (q[j] + 2 * np.pi, q[j] - 2 * np.pi):
            if lower[j] <= t <= upper[j] and abs(t - q_ref[j]) < abs(out[j] - q_ref[j]):
                out[j] = t
    return out


def _vee_antisym(R: Array) -> Array:
    m = xp(R)
    return m.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]],
        axis=-1,
    )


def log3(R: Array) -> Array:
    """SO(3) logarithm ``[..., 3, 3] -> [..., 3]`` (rotation vector, rad), robust near 0 and pi."""
    m = xp(R)
    tr = R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2]
    cos = m.clip((tr - 1.0) * 0.5, -1.0, 1.0)
    theta = m.arccos(cos)
    v = _vee_antisym(R)  # = 2 sin(theta) * axis
    sin = m.sin(theta)
    small = theta < 1e-4
    safe_sin = m.where(small, m.ones_like(sin), sin)
    factor = m.where(small, 0.5 + theta * theta / 12.0, theta / (2.0 * safe_sin))
    general = factor[..., None] * v
    # near pi: axis from the symmetric part (R + R^T)/2 - cos I = (1 - cos) a a^T
    Bs = 0.5 * (R + m.swapaxes(R, -1, -2)) - cos[..., None, None] * const(_I3, R)
    d0, d1, d2 = Bs[..., 0, 0], Bs[..., 1, 1], Bs[..., 2, 2]
    pick0 = (d0 >= d1) & (d0 >= d2)
    pick1 = (~pick0) & (d1 >= d2)
    col = m.where(
        pick0[..., None], Bs[..., :, 0], m.where(pick1[..., None], Bs[..., :, 1], Bs[..., :, 2])
    )
    norm = m.sqrt((col * col).sum(-1, keepdims=True))
    axis = col / m.where(norm > 1e-12, norm, m.ones_like(norm))
    sign = m.where((axis * v).sum(-1, keepdims=True) < 0, -m.ones_like(norm), m.ones_like(norm))
    near_pi = (theta > np.pi - 1e-3)[..., None]
    return m.where(near_pi, sign * axis * theta[..., None], general)


def rotation_angle(R_a: Array, R_b: Array) -> Array:
    """Geodesic angle (rad) between rotations ``[..., 3, 3]`` -> ``[...]``."""
    m = xp(R_a)
    Rrel = R_a @ m.swapaxes(R_b, -1, -2)
    tr = Rrel[..., 0, 0] + Rrel[..., 1, 1] + Rrel[..., 2, 2]
    return m.arccos(m.clip((tr - 1.0) * 0.5, -1.0, 1.0))


def pose_error(ee_pos: Array, ee_rot: Array, goal_pos: Array, goal_rot: Array) -> Array:
    """The paper's ``errorIK``: ``[x_g - x_ee, log(R_g R_ee^T)^vee]`` -> ``[..., 6]``."""
    m = xp(ee_pos)
    rot = log3(goal_rot @ m.swapaxes(ee_rot, -1, -2))
    return m.concatenate([goal_pos - ee_pos, rot], axis=-1)
