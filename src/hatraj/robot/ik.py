"""Damped least-squares numerical IK for the max-manipulability valid goal configuration.

The paper's ``errorIK`` (6-D error: position, ``log(R_g R_ee^T)^vee``) and DLS step
``dxi = (J^T J + lambda I)^-1 J^T e``, run for ``ik.attempts`` random restarts at once (one
batch), each wrapped to [-pi, pi] after every update; when none of them gives a valid
solution, a second batch of ``ik.retry_attempts`` restarts runs ``ik.retry_max_iters``
iterations (goals near singular postures converge slowly). Converged attempts are checked
for validity (the project's collision model), deduplicated, and the one with the largest
manipulability ``sqrt(det(J J^T))`` is returned; when there is none, ``detail`` says why
(out of reach, or which pair blocks the solutions), so a user can move the goal.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
from numba import njit

from hatraj.core.config import IKConfig
from hatraj.robot.collision import CollisionModel
from hatraj.robot.fast_check import _frames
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
    detail: str = ""  # why not, for a user: the closest miss, or the pairs that block

    @property
    def success(self) -> bool:
        return self.q is not None


@njit(cache=True)
def _log3(R, out) -> None:
    """Scalar port of :func:`hatraj.robot.kinematics.log3` into ``out [3]``."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    cos = min(max((tr - 1.0) * 0.5, -1.0), 1.0)
    theta = math.acos(cos)
    v0, v1, v2 = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]
    if theta > math.pi - 1e-3:  # axis from the symmetric part (R + R^T)/2 - cos I
        d0, d1, d2 = R[0, 0] - cos, R[1, 1] - cos, R[2, 2] - cos
        if d0 >= d1 and d0 >= d2:
            k = 0
        elif d1 >= d2:
            k = 1
        else:
            k = 2
        c0 = 0.5 * (R[0, k] + R[k, 0]) - (cos if k == 0 else 0.0)
        c1 = 0.5 * (R[1, k] + R[k, 1]) - (cos if k == 1 else 0.0)
        c2 = 0.5 * (R[2, k] + R[k, 2]) - (cos if k == 2 else 0.0)
        norm = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        if norm <= 1e-12:
            norm = 1.0
        sign = -1.0 if (c0 * v0 + c1 * v1 + c2 * v2) / norm < 0 else 1.0
        out[0], out[1], out[2] = (
            sign * c0 / norm * theta,
            sign * c1 / norm * theta,
            sign * c2 / norm * theta,
        )
        return
    factor = 0.5 + theta * theta / 12.0 if theta < 1e-4 else theta / (2.0 * math.sin(theta))
    out[0], out[1], out[2] = factor * v0, factor * v1, factor * v2


@njit(cache=True)
def _dls(xi, A, B, C, p0, axis, ee_R, ee_p, goal_p, goal_R, damping, ptol, otol, step, iters, err):
    """The DLS iterations of :func:`dls_iterations`, one attempt at a time, in place: each
    row of ``xi [A, 6]`` iterates until its error meets the tolerances (then it is frozen)
    or ``iters`` updates; ``err [A, 6]`` gets the last evaluated error of each row."""
    rot = np.empty((7, 3, 3))
    pos = np.empty((7, 3))
    Ree = np.empty((3, 3))
    Rrel = np.empty((3, 3))
    J = np.empty((6, 6))
    H = np.empty((6, 6))
    g = np.empty(6)
    e = np.empty(6)
    w = np.empty(3)
    for a in range(xi.shape[0]):
        q = xi[a]
        for _ in range(iters):
            _frames(q, A, B, C, p0, rot, pos)
            for i in range(3):
                acc = pos[6, i]
                for j in range(3):
                    acc += rot[6, i, j] * ee_p[j]
                    s = 0.0
                    for m in range(3):
                        s += rot[6, i, m] * ee_R[m, j]
                    Ree[i, j] = s
                e[i] = goal_p[i] - acc
                w[i] = acc  # EE position
            for i in range(3):  # R_g R_ee^T
                for j in range(3):
                    s = 0.0
                    for m in range(3):
                        s += goal_R[i, m] * Ree[j, m]
                    Rrel[i, j] = s
            _log3(Rrel, e[3:])
            if (
                math.sqrt(e[0] ** 2 + e[1] ** 2 + e[2] ** 2) < ptol
                and math.sqrt(e[3] ** 2 + e[4] ** 2 + e[5] ** 2) < otol
            ):
                break
            for k in range(6):  # column k: [z x (p_ee - o_k); z], z = R_k axis_k
                z0 = (
                    rot[k + 1, 0, 0] * axis[k, 0]
                    + rot[k + 1, 0, 1] * axis[k, 1]
                    + rot[k + 1, 0, 2] * axis[k, 2]
                )
                z1 = (
                    rot[k + 1, 1, 0] * axis[k, 0]
                    + rot[k + 1, 1, 1] * axis[k, 1]
                    + rot[k + 1, 1, 2] * axis[k, 2]
                )
                z2 = (
                    rot[k + 1, 2, 0] * axis[k, 0]
                    + rot[k + 1, 2, 1] * axis[k, 1]
                    + rot[k + 1, 2, 2] * axis[k, 2]
                )
                r0, r1, r2 = w[0] - pos[k + 1, 0], w[1] - pos[k + 1, 1], w[2] - pos[k + 1, 2]
                J[0, k] = z1 * r2 - z2 * r1
                J[1, k] = z2 * r0 - z0 * r2
                J[2, k] = z0 * r1 - z1 * r0
                J[3, k], J[4, k], J[5, k] = z0, z1, z2
            for i in range(6):
                s = 0.0
                for m in range(6):
                    s += J[m, i] * e[m]
                g[i] = s
                for j in range(6):
                    s = 0.0
                    for m in range(6):
                        s += J[m, i] * J[m, j]
                    H[i, j] = s + (damping if i == j else 0.0)
            dx = np.linalg.solve(H, g)
            for k in range(6):
                d = min(max(dx[k], -step), step)
                q[k] = (q[k] + d + math.pi) % (2 * math.pi) - math.pi
        for k in range(6):
            err[a, k] = e[k]


def dls_iterations(
    collision: CollisionModel,
    goal_pos: np.ndarray,
    goal_rot: np.ndarray,
    xi: np.ndarray,
    cfg: IKConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """Run DLS from ``xi [A, 6]``; returns final ``xi [A, 6]`` and the last evaluated
    errors ``[A, 6]`` (an attempt stops, frozen, once its error meets the tolerances).
    Compiled, one attempt at a time; the batched numpy form is
    :func:`dls_iterations_reference` (the same iteration)."""
    ch = collision.chain
    out = np.array(xi, dtype=np.float64, order="C", copy=True)
    err = np.zeros((len(out), DOF))
    _dls(
        out,
        ch.A,
        ch.B,
        ch.C,
        ch.p0,
        ch.axis,
        ch.ee_R,
        ch.ee_p,
        np.ascontiguousarray(goal_pos, dtype=np.float64),
        np.ascontiguousarray(goal_rot, dtype=np.float64),
        float(cfg.damping),
        float(cfg.position_tol),
        float(cfg.orientation_tol),
        float(cfg.step_limit),
        int(cfg.max_iters),
        err,
    )
    return out, err


def dls_iterations_reference(
    collision: CollisionModel,
    goal_pos: np.ndarray,
    goal_rot: np.ndarray,
    xi: np.ndarray,
    cfg: IKConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`dls_iterations` batched in numpy over the attempts (the reference)."""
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


def _converge(
    collision: CollisionModel,
    goal_pos: np.ndarray,
    goal_rot: np.ndarray,
    cfg: IKConfig,
    rng: np.random.Generator,
    attempts: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``attempts`` random restarts: ``(xi [A, 6], position error [A] m, rotation [A] rad)``."""
    # the paper's restarts: drawn in [-pi, pi], where every update is normalized to
    xi0 = rng.uniform(-math.pi, math.pi, size=(attempts, DOF))
    xi, e = dls_iterations(collision, goal_pos, goal_rot, xi0, cfg)
    return xi, np.linalg.norm(e[:, :3], axis=1), np.linalg.norm(e[:, 3:], axis=1)


def _blocked_detail(
    collision: CollisionModel, cand: np.ndarray, obstacles: np.ndarray | None
) -> str:
    """Which pairs block the converged (invalid) solutions ``cand [S, 6]``, on the meshes."""
    from hatraj.robot.collision import REASONS

    lim = ~np.all((cand >= collision.lower) & (cand <= collision.upper), axis=-1)
    v = collision.exact.check(cand[~lim], obstacles)
    pairs: dict[str, float] = {}
    for name, d in zip(v.closest, v.distance):
        if name:
            pairs[name] = min(pairs.get(name, np.inf), float(d))
    parts = [f"{k} at {1e3 * d:.1f} mm" for k, d in sorted(pairs.items(), key=lambda x: x[1])]
    if lim.any():
        parts.append(f"{REASONS[0]} ({int(lim.sum())})")
    return (
        f"all {len(cand)} IK solutions blocked "
        f"(clearance {1e3 * collision.cfg.clearance:.0f} mm): " + ", ".join(parts[:4])
    )


def solve_ik(
    collision: CollisionModel,
    goal_pos: np.ndarray,
    goal_rot: np.ndarray,
    cfg: IKConfig,
    rng: np.random.Generator,
    obstacles: np.ndarray | None = None,
    stop: Callable[[], bool] | None = None,
) -> IKResult:
    """Max-manipulability valid IK solution of the EE goal pose (position [3] m, rotation
    [3, 3]) among ``cfg.attempts`` random restarts (then ``cfg.retry_attempts`` more, with
    ``cfg.retry_max_iters``, when none is valid and ``stop()``, a deadline, is not yet
    true); obstacles ``[N, 7]``."""
    goal_pos = np.asarray(goal_pos, dtype=float)
    goal_rot = np.asarray(goal_rot, dtype=float)
    batches = [(cfg.attempts, cfg)]
    if cfg.retry_attempts > 0:
        batches.append(
            (cfg.retry_attempts, dataclasses.replace(cfg, max_iters=cfg.retry_max_iters))
        )
    cand_l, pe_l, oe_l, valid_l, closest = [], [], [], [], (np.inf, np.inf)
    n_conv = 0
    for b, (attempts, bcfg) in enumerate(batches):
        if b > 0 and stop is not None and stop():
            batches = batches[:b]
            break
        xi, pe, oe = _converge(collision, goal_pos, goal_rot, bcfg, rng, attempts)
        k = int(np.argmin(pe + oe))
        closest = min(closest, (float(pe[k]), float(oe[k])))
        conv = (pe < cfg.position_tol) & (oe < cfg.orientation_tol)
        n_conv += int(conv.sum())
        if conv.any():
            # restarts converge to a few IK branches: each distinct solution checked once
            idx = np.nonzero(conv)[0][_dedup_index(xi[conv], cfg.dedup_tol)]
            valid = np.atleast_1d(collision.is_valid(xi[idx], obstacles))
            cand_l.append(xi[idx])
            pe_l.append(pe[idx])
            oe_l.append(oe[idx])
            valid_l.append(valid)
            if np.any(valid):
                break
    empty = np.zeros((0, DOF))
    if n_conv == 0:
        return IKResult(
            None,
            0.0,
            empty,
            0,
            closest[0],
            closest[1],
            "not_converged",
            f"out of reach: the closest of {sum(b[0] for b in batches)} attempts ends "
            f"{1e2 * closest[0]:.1f} cm / {np.degrees(closest[1]):.1f} deg from the goal",
        )
    cand, cpe, coe = np.concatenate(cand_l), np.concatenate(pe_l), np.concatenate(oe_l)
    valid = np.concatenate(valid_l)
    if not valid.any():
        return IKResult(
            None,
            0.0,
            empty,
            n_conv,
            float(cpe.min()),
            float(coe.min()),
            "no_valid_solution",
            _blocked_detail(collision, _dedup(cand, cfg.dedup_tol), obstacles),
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


def _dedup_index(q: np.ndarray, tol: float) -> list[int]:
    """Indices of the rows of ``q [S, 6]`` that differ from every earlier kept row by more
    than ``tol`` (rad, max norm)."""
    keep: list[int] = []
    for i in range(len(q)):
        if all(np.abs(q[i] - q[j]).max() > tol for j in keep):
            keep.append(i)
    return keep


def _dedup(q: np.ndarray, tol: float) -> np.ndarray:
    """Rows of ``q [S, 6]`` that differ from every earlier kept row by more than ``tol``."""
    return q[_dedup_index(q, tol)]
