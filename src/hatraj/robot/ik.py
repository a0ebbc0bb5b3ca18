"""Damped least-squares numerical IK for the max-manipulability valid goal configuration.

The paper's ``errorIK`` (6-D error: position, ``log(R_g R_ee^T)^vee``) and DLS step
``dxi = (J^T J + lambda I)^-1 J^T e``, run for ``ik.attempts`` random restarts at once (one
batch), each wrapped to [-pi, pi] after every update. Converged attempts are checked for
validity (the project's collision model), deduplicated, and the one with the largest
manipulability ``sqrt(det(J J^T))`` is returned.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hatraj.core.config import IKConfig
from hatraj.robot.collision import CollisionModel
from hatraj.robot.kinematics import (
    ee_jacobian,
    forward_kinematics,
    manipulability,
    pose_error,
    wrap_to_pi,
)
from hatraj.robot.ur5 import DOF

__all__ = ["IKResult", "solve_ik"]


@dataclasses.dataclass
class IKResult:
    """Outcome of :func:`solve_ik`. ``q`` is None when the goal is unreachable."""

    q: np.ndarray | None  # [6] rad, the max-manipulability valid solution
    manipulability: float
    solutions: np.ndarray  # [S, 6] distinct valid solutions, best first
    n_converged: int  # attempts that met the tolerances (before validity and dedup)
    position_error: float  # m, of q
    orientation_error: float  # rad, of q
    reason: str  # "ok", "not_converged" or "no_valid_solution"

    @property
    def success(self) -> bool:
        return self.q is not None


def dls_iterations(
    collision: CollisionModel,
    goal_pos: np.ndarray,
    goal_rot: np.ndarray,
    xi: np.ndarray,
    cfg: IKConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """Run DLS from ``xi [A, 6]``; returns final ``xi [A, 6]`` and final errors ``[A, 6]``."""
    chain = collision.chain
    eye = np.eye(DOF) * cfg.damping
    done = np.zeros(len(xi), dtype=bool)
    e = np.zeros((len(xi), DOF))
    for _ in range(cfg.max_iters):
        fk = forward_kinematics(chain, xi)
        e = pose_error(fk.ee_pos, fk.ee_rot, goal_pos, goal_rot)
        done = (np.linalg.norm(e[:, :3], axis=1) < cfg.position_tol) & (
            np.linalg.norm(e[:, 3:], axis=1) < cfg.orientation_tol
        )
        if done.all():
            break
        J = ee_jacobian(chain, xi, fk)
        Jt = np.swapaxes(J, -1, -2)
        dxi = np.linalg.solve(Jt @ J + eye, (Jt @ e[..., None]))[..., 0]
        dxi = np.clip(dxi, -cfg.step_limit, cfg.step_limit)
        xi = np.where(done[:, None], xi, wrap_to_pi(xi + dxi))
    return xi, e


def solve_ik(
    collision: CollisionModel,
    goal_pos: np.ndarray,
    goal_rot: np.ndarray,
    cfg: IKConfig,
    rng: np.random.Generator,
    obstacles: np.ndarray | None = None,
) -> IKResult:
    """Max-manipulability valid IK solution of the EE goal pose (position [3] m, rotation
    [3, 3]) among ``cfg.attempts`` random restarts; obstacles ``[N, 7]``."""
    goal_pos = np.asarray(goal_pos, dtype=float)
    goal_rot = np.asarray(goal_rot, dtype=float)
    xi0 = rng.uniform(collision.lower, collision.upper, size=(cfg.attempts, DOF))
    xi, e = dls_iterations(collision, goal_pos, goal_rot, xi0, cfg)
    pe = np.linalg.norm(e[:, :3], axis=1)
    oe = np.linalg.norm(e[:, 3:], axis=1)
    conv = (pe < cfg.position_tol) & (oe < cfg.orientation_tol)
    n_conv = int(conv.sum())
    empty = np.zeros((0, DOF))
    if n_conv == 0:
        return IKResult(None, 0.0, empty, 0, float(pe.min()), float(oe.min()), "not_converged")
    cand, cpe, coe = xi[conv], pe[conv], oe[conv]
    valid = collision.is_valid(cand, obstacles)
    if not valid.any():
        return IKResult(
            None, 0.0, empty, n_conv, float(cpe.min()), float(coe.min()), "no_valid_solution"
        )
    cand, cpe, coe = cand[valid], cpe[valid], coe[valid]
    man = manipulability(ee_jacobian(collision.chain, cand))
    order = np.argsort(-man, kind="stable")
    keep: list[int] = []
    for i in order:  # deduplicate, best first
        if all(np.abs(cand[i] - cand[j]).max() > cfg.dedup_tol for j in keep):
            keep.append(int(i))
    best = keep[0]
    return IKResult(
        q=cand[best].copy(),
        manipulability=float(man[best]),
        solutions=cand[keep].copy(),
        n_converged=n_conv,
        position_error=float(cpe[best]),
        orientation_error=float(coe[best]),
        reason="ok",
    )
