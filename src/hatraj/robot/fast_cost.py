"""The differentiable constraint cost ``C(q)`` compiled (numba), with its gradient, and the
thin torch wrapper the guidance and the margin escape call.

The same distances as the compiled verdicts (:mod:`hatraj.robot.fast_check`: the broad phase
of one capsule per link, the fitted capsules where it is below ``collision.cost_margin``,
the larger bound), the same cost as :meth:`hatraj.robot.collision.CollisionModel.cost`:
``sum relu(margin - d)^2`` over the environment pairs, ``self_weight`` times the self pairs'
sum, ``floor_weight`` times the table's. The gradient is analytic: the distance of two
segments moves with its closest points (``dd/dx`` the unit separation at each endpoint,
weighted by where the closest point lies), a world point with every joint before its frame
(``dx/dq_k = w_k x (x - o_k)``, the revolute Jacobian), the tabulated upper arm's height
with its table's slope. One implementation: the torch path is :class:`CompiledCost`, an
``autograd.Function`` around :func:`cost_and_gradient` (float64 on the CPU, the result in
the caller's dtype and device).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from numba import njit

from hatraj.robot.fast_check import _closest, _f64, _frames, _owned, _place

__all__ = ["CompiledCost", "cost_and_gradient", "cost_static"]


@njit(cache=True, inline="always")
def _separation(p1, q1, p2, q2, u):
    """The segments' distance (as :func:`hatraj.robot.fast_check._segment_distance`), the
    unit vector ``u [3]`` from the second's closest point to the first's (zero where they
    touch) and the closest-point parameters: ``(d, s, t)``."""
    s, t = _closest(p1, q1, p2, q2)
    n2 = 0.0
    for i in range(3):
        u[i] = (p1[i] + (q1[i] - p1[i]) * s) - (p2[i] + (q2[i] - p2[i]) * t)
        n2 += u[i] * u[i]
    if n2 > 1e-18:
        d = math.sqrt(n2)
        for i in range(3):
            u[i] /= d
    else:
        d = math.sqrt(1e-18)
        for i in range(3):
            u[i] = 0.0
    return d, s, t


@njit(cache=True, inline="always")
def _push(F, Mo, j, x, gx, gy, gz) -> None:
    """Add the gradient ``(gx, gy, gz)`` of the cost at the world point ``x`` carried by
    frame ``j``: its force ``F[j]`` and moment about the origin ``Mo[j]``."""
    F[j, 0] += gx
    F[j, 1] += gy
    F[j, 2] += gz
    Mo[j, 0] += x[1] * gz - x[2] * gy
    Mo[j, 1] += x[2] * gx - x[0] * gz
    Mo[j, 2] += x[0] * gy - x[1] * gx


@njit(cache=True, inline="always")
def _push_segment(F, Mo, j, a, b, w, u) -> None:
    """The gradient ``w * u`` at the point ``a + s (b - a)`` of a segment, as the endpoints'
    share (``1 - s`` at ``a``, ``s`` at ``b``); ``w [2]`` holds ``(scale, s)``."""
    g, s = w[0], w[1]
    _push(F, Mo, j, a, g * (1.0 - s) * u[0], g * (1.0 - s) * u[1], g * (1.0 - s) * u[2])
    _push(F, Mo, j, b, g * s * u[0], g * s * u[1], g * s * u[2])


@njit(cache=True)
def _cost_grad(
    qs, A, B, C, p0, axis, joint, p1, p2, radius, link, cjoint, cp1, cp2, cradius, cpairs,
    sp_i, sp_j, sp_lp, r_self, floor_p1, floor_p2, r_floor, lift, obstacles, mask,
    margin, w_self, w_floor, cost, grad,
) -> None:  # fmt: skip
    """``cost [M]`` (m^2) and ``grad [M, 6]`` (m^2/rad) of ``qs [M, 6]``; ``obstacles
    [K, N, 7]`` and ``mask [K, N]`` with ``K`` 1 (one set for all) or ``M``."""
    nC, nL, nO = p1.shape[0], cp1.shape[0], obstacles.shape[1]
    rot, pos = np.empty((7, 3, 3)), np.empty((7, 3))
    w1, w2 = np.empty((nC, 3)), np.empty((nC, 3))
    c1, c2 = np.empty((nL, 3)), np.empty((nL, 3))
    coarse_env = np.empty((nL, nO))
    coarse_self = np.empty(cpairs.shape[0])
    F, Mo = np.empty((7, 3)), np.empty((7, 3))
    u, uc = np.empty(3), np.empty(3)
    cu_env = np.empty((nL, nO, 3))
    s_env = np.empty((nL, nO))  # the link segment's closest-point parameter
    cu_self = np.empty((cpairs.shape[0], 3))
    cst_self = np.empty((cpairs.shape[0], 2))
    wgt = np.empty(2)
    G = lift.shape[0] - 1
    for m in range(qs.shape[0]):
        q = qs[m]
        ob = obstacles[m if obstacles.shape[0] > 1 else 0]
        mk = mask[m if mask.shape[0] > 1 else 0]
        _frames(q, A, B, C, p0, rot, pos)
        _place(rot, pos, joint, p1, w1)
        _place(rot, pos, joint, p2, w2)
        _place(rot, pos, cjoint, cp1, c1)
        _place(rot, pos, cjoint, cp2, c2)
        F[:] = 0.0
        Mo[:] = 0.0
        e_sum = s_sum = f_sum = 0.0
        # environment: the link's broad phase, then its fitted capsules where it is close
        for li in range(nL):
            for n in range(nO):
                if not mk[n]:
                    coarse_env[li, n] = np.inf
                    continue
                d, s, t = _separation(c1[li], c2[li], ob[n, 0:3], ob[n, 3:6], uc)
                coarse_env[li, n] = d - cradius[li] - ob[n, 6]
                cu_env[li, n] = uc
                s_env[li, n] = s
        for ci in range(nC):
            li = link[ci]
            for n in range(nO):
                dc = coarse_env[li, n]
                if not dc < margin:
                    continue
                d, s, t = _separation(w1[ci], w2[ci], ob[n, 0:3], ob[n, 3:6], u)
                fine = d - radius[ci] - ob[n, 6]
                h = margin - max(fine, dc)
                if h <= 0.0:
                    continue
                e_sum += h * h
                wgt[0] = -2.0 * h
                if fine >= dc:
                    wgt[1] = s
                    _push_segment(F, Mo, joint[ci], w1[ci], w2[ci], wgt, u)
                else:
                    wgt[1] = s_env[li, n]
                    _push_segment(F, Mo, cjoint[li], c1[li], c2[li], wgt, cu_env[li, n])
        # self: the coarse link pairs, then their capsule pairs where close
        for k in range(cpairs.shape[0]):
            a, b = cpairs[k, 0], cpairs[k, 1]
            d, s, t = _separation(c1[a], c2[a], c1[b], c2[b], uc)
            coarse_self[k] = d - cradius[a] - cradius[b]
            cu_self[k] = uc
            cst_self[k, 0], cst_self[k, 1] = s, t
        for k in range(sp_i.shape[0]):
            lp = sp_lp[k]
            dc = coarse_self[lp]
            if not dc < margin:
                continue
            i, j = sp_i[k], sp_j[k]
            d, s, t = _separation(w1[i], w2[i], w1[j], w2[j], u)
            fine = d - r_self[k]
            h = margin - max(fine, dc)
            if h <= 0.0:
                continue
            s_sum += h * h
            g = -2.0 * h * w_self
            if fine >= dc:
                wgt[0], wgt[1] = g, s
                _push_segment(F, Mo, joint[i], w1[i], w2[i], wgt, u)
                wgt[0], wgt[1] = -g, t
                _push_segment(F, Mo, joint[j], w1[j], w2[j], wgt, u)
            else:
                a, b = cpairs[lp, 0], cpairs[lp, 1]
                wgt[0], wgt[1] = g, cst_self[lp, 0]
                _push_segment(F, Mo, cjoint[a], c1[a], c2[a], wgt, cu_self[lp])
                wgt[0], wgt[1] = -g, cst_self[lp, 1]
                _push_segment(F, Mo, cjoint[b], c1[b], c2[b], wgt, cu_self[lp])
        # table top: capsule endpoints' heights, and the tabulated upper arm
        for k in range(floor_p1.shape[0]):
            c = floor_p1[k]
            h = margin - (w1[c, 2] - r_floor[k])
            if h > 0.0:
                f_sum += h * h
                _push(F, Mo, joint[c], w1[c], 0.0, 0.0, -2.0 * h * w_floor)
        n1 = floor_p1.shape[0]
        for k in range(floor_p2.shape[0]):
            c = floor_p2[k]
            h = margin - (w2[c, 2] - r_floor[n1 + k])
            if h > 0.0:
                f_sum += h * h
                _push(F, Mo, joint[c], w2[c], 0.0, 0.0, -2.0 * h * w_floor)
        aq = q[1] + math.pi
        aq = aq - (2 * math.pi) * math.floor(aq / (2 * math.pi))
        uq = aq * (G / (2 * math.pi))
        i0 = min(max(math.floor(uq), 0.0), G - 1.0)
        wq = uq - i0
        il = int(i0)
        h = margin - (lift[il] * (1 - wq) + lift[il + 1] * wq)
        for k in range(6):
            grad[m, k] = 0.0
        if h > 0.0:
            f_sum += h * h
            grad[m, 1] += -2.0 * h * w_floor * (lift[il + 1] - lift[il]) * (G / (2 * math.pi))
        cost[m] = e_sum + w_self * s_sum + w_floor * f_sum
        # the points' gradients to the joints: joint k turns every frame after it about
        # its world axis through its origin (frame k + 1)
        fx = fy = fz = mx = my = mz = 0.0
        for k in range(5, -1, -1):
            j = k + 1
            fx, fy, fz = fx + F[j, 0], fy + F[j, 1], fz + F[j, 2]
            mx, my, mz = mx + Mo[j, 0], my + Mo[j, 1], mz + Mo[j, 2]
            o = pos[j]
            # moment about the joint's origin: M - o x F
            tx = mx - (o[1] * fz - o[2] * fy)
            ty = my - (o[2] * fx - o[0] * fz)
            tz = mz - (o[0] * fy - o[1] * fx)
            wx = rot[j, 0, 0] * axis[k, 0] + rot[j, 0, 1] * axis[k, 1] + rot[j, 0, 2] * axis[k, 2]
            wy = rot[j, 1, 0] * axis[k, 0] + rot[j, 1, 1] * axis[k, 1] + rot[j, 1, 2] * axis[k, 2]
            wz = rot[j, 2, 0] * axis[k, 0] + rot[j, 2, 1] * axis[k, 1] + rot[j, 2, 2] * axis[k, 2]
            grad[m, k] += wx * tx + wy * ty + wz * tz


def cost_static(collision) -> tuple:
    """The compiled cost's fixed arguments for a
    :class:`hatraj.robot.collision.CollisionModel` (its chain, capsules and weights)."""
    fast = collision.fast  # the verdicts' arrays, in their order
    st = fast._static
    return (*st[2:6], _f64(collision.chain.axis), *st[6:])


def cost_and_gradient(
    collision,
    q: np.ndarray,
    obstacles: np.ndarray | None = None,
    mask: np.ndarray | None = None,
    margin: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``(C [...], dC/dq [..., 6])`` of ``q [..., 6]`` rad (m^2, m^2/rad) among
    ``obstacles [..., N, 7]`` (broadcast against ``q``'s leading shape; ``mask [..., N]``,
    False = padding), float64, compiled; ``margin`` (m) the hinge's, default
    ``collision.cost_margin``."""
    q = np.asarray(q, dtype=np.float64)
    lead = q.shape[:-1]
    qs = _f64(q.reshape(-1, 6))
    M = len(qs)
    if obstacles is None or np.shape(obstacles)[-2] == 0:
        obs = np.zeros((1, 0, 7))
        mk = np.ones((1, 0), dtype=np.bool_)
    else:
        o = np.asarray(obstacles, dtype=np.float64)
        N = o.shape[-2]
        obs = o[None] if o.ndim == 2 else np.broadcast_to(o, (*lead, N, 7)).reshape(-1, N, 7)
        if mask is None:
            mk = np.ones((1, N), dtype=np.bool_)
        else:
            mk = np.asarray(mask, dtype=np.bool_)
            mk = mk[None] if mk.ndim == 1 else np.broadcast_to(mk, (*lead, N)).reshape(-1, N)
        if obs.shape[0] != mk.shape[0]:
            K = max(obs.shape[0], mk.shape[0])
            obs = np.broadcast_to(obs, (K, N, 7))
            mk = np.broadcast_to(mk, (K, N))
        obs, mk = _f64(obs), _owned(mk, np.bool_)
    cfg = collision.cfg
    cost = np.empty(M)
    grad = np.empty((M, 6))
    _cost_grad(
        qs, *collision._cost_static, obs, mk,
        float(cfg.cost_margin if margin is None else margin), float(cfg.self_weight),
        float(cfg.floor_weight), cost, grad,
    )  # fmt: skip
    return cost.reshape(lead), grad.reshape(*lead, 6)


class CompiledCost(torch.autograd.Function):
    """``C(q)`` of a torch ``q [..., 6]`` through :func:`cost_and_gradient`: the value in
    ``q``'s dtype and device, the gradient saved for the backward pass."""

    @staticmethod
    def forward(ctx, q, collision, obstacles, mask):
        obs = None if obstacles is None else obstacles.detach().cpu().double().numpy()
        mk = None if mask is None else mask.detach().cpu().numpy()
        c, g = cost_and_gradient(collision, q.detach().cpu().double().numpy(), obs, mk)
        ctx.save_for_backward(torch.as_tensor(g, dtype=q.dtype, device=q.device))
        return torch.as_tensor(c, dtype=q.dtype, device=q.device)

    @staticmethod
    def backward(ctx, grad_out):
        (g,) = ctx.saved_tensors
        return grad_out[..., None] * g, None, None, None
