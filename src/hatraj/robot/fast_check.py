"""Compiled validity verdicts of the capsule model (numba), for one configuration at a time.

The same definition as :meth:`hatraj.robot.collision.CollisionModel.invalid_reason` (joint
limits, then environment, self and table at ``collision.clearance``; the broad phase of one
mesh-enclosing capsule per link, then the fitted capsules where it is below the clearance),
written as scalar loops so that one configuration costs microseconds instead of the hundred
numpy calls of the batched code: OMPL's validity callback, its motion validator and IK
filtering check configurations one by one. Each configuration gets its reason and whether it
is a *near miss* (a capsule failure: the capsules enclose the meshes, so only the meshes can
confirm it), which the caller re-decides on the meshes exactly as the batched code does.
``tests/robot/test_fast_check.py`` checks the verdicts against the batched numpy code on
random and near-contact configurations.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["FastCheck"]


@njit(cache=True, inline="always")
def _closest(p1, q1, p2, q2):
    """The closest-point parameters ``(s, t)`` of the segments ``p1 q1`` and ``p2 q2`` (the
    clamps of :func:`hatraj.robot.geometry.segment_distance`)."""
    d1x, d1y, d1z = q1[0] - p1[0], q1[1] - p1[1], q1[2] - p1[2]
    d2x, d2y, d2z = q2[0] - p2[0], q2[1] - p2[1], q2[2] - p2[2]
    rx, ry, rz = p1[0] - p2[0], p1[1] - p2[1], p1[2] - p2[2]
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    b = d1x * d2x + d1y * d2y + d1z * d2z
    c = d1x * rx + d1y * ry + d1z * rz
    f = d2x * rx + d2y * ry + d2z * rz
    eps = 1e-12
    a_ok, e_ok = a > eps, e > eps
    a_s = a if a_ok else 1.0
    e_s = e if e_ok else 1.0
    denom = a * e - b * b
    den_ok = denom > 1e-9 * a_s * e_s
    s = min(max((b * f - c * e) / denom, 0.0), 1.0) if den_ok else 0.0
    t = (b * s + f) / e_s
    if t < 0.0:
        s = min(max(-c / a_s, 0.0), 1.0)
    elif t > 1.0:
        s = min(max((b - c) / a_s, 0.0), 1.0)
    t = min(max(t, 0.0), 1.0)
    if not a_ok:
        s = 0.0
    if e_ok:
        if not a_ok:
            t = min(max(f / e_s, 0.0), 1.0)
    else:
        t = 0.0
    if a_ok and not e_ok:
        s = min(max(-c / a_s, 0.0), 1.0)
    return s, t


@njit(cache=True, inline="always")
def _segment_distance(p1, q1, p2, q2) -> float:
    """Scalar port of :func:`hatraj.robot.geometry.segment_distance` (same clamps)."""
    s, t = _closest(p1, q1, p2, q2)
    dx = (p1[0] + (q1[0] - p1[0]) * s) - (p2[0] + (q2[0] - p2[0]) * t)
    dy = (p1[1] + (q1[1] - p1[1]) * s) - (p2[1] + (q2[1] - p2[1]) * t)
    dz = (p1[2] + (q1[2] - p1[2]) * s) - (p2[2] + (q2[2] - p2[2]) * t)
    return math.sqrt(max(dx * dx + dy * dy + dz * dz, 1e-18))


@njit(cache=True)
def _frames(q, A, B, C, p0, rot, pos) -> None:
    """World frames of the base and joints 1..6 into ``rot [7, 3, 3]``, ``pos [7, 3]``
    (the recursion of :func:`hatraj.robot.kinematics.forward_kinematics`)."""
    for i in range(3):
        for j in range(3):
            rot[0, i, j] = 1.0 if i == j else 0.0
        pos[0, i] = 0.0
    local = np.empty((3, 3))
    for k in range(6):
        s = math.sin(q[k])
        c1 = 1.0 - math.cos(q[k])
        for i in range(3):
            for j in range(3):
                local[i, j] = A[k, i, j] + s * B[k, i, j] + c1 * C[k, i, j]
        for i in range(3):
            acc = 0.0
            for j in range(3):
                acc += rot[k, i, j] * p0[k, j]
            pos[k + 1, i] = pos[k, i] + acc
        for i in range(3):
            for j in range(3):
                acc = 0.0
                for m in range(3):
                    acc += rot[k, i, m] * local[m, j]
                rot[k + 1, i, j] = acc


@njit(cache=True)
def _frames_batch(qs, A, B, C, p0, rot, pos) -> None:
    """:func:`_frames` of every configuration of ``qs [M, 6]`` into ``rot [M, 7, 3, 3]``,
    ``pos [M, 7, 3]``."""
    for m in range(qs.shape[0]):
        _frames(qs[m], A, B, C, p0, rot[m], pos[m])


@njit(cache=True)
def _place(rot, pos, joint, local, out) -> None:
    """World points ``out [n, 3]`` of the joint-frame points ``local [n, 3]``."""
    for n in range(local.shape[0]):
        j = joint[n]
        for i in range(3):
            out[n, i] = (
                rot[j, i, 0] * local[n, 0]
                + rot[j, i, 1] * local[n, 1]
                + rot[j, i, 2] * local[n, 2]
                + pos[j, i]
            )


@njit(cache=True)
def _config_distances(
    q, A, B, C, p0, joint, p1, p2, radius, link, cjoint, cp1, cp2, cradius, cpairs,
    sp_i, sp_j, sp_lp, r_self, floor_p1, floor_p2, r_floor, lift, obstacles, thr,
    rot, pos, w1, w2, c1, c2, coarse_env, coarse_self, env, slf, flr,
) -> None:  # fmt: skip
    """The capsule model's distances of one configuration ``q [6]`` into ``env [C, N]``,
    ``slf [P]``, ``flr [F]`` (the scalar port of
    :meth:`hatraj.robot.collision.CollisionModel.distances`: broad phase, then the fitted
    capsules of the pairs whose broad-phase distance is below ``thr``, the larger bound);
    the other arguments after ``thr`` are scratch buffers."""
    nC, nL, nO = p1.shape[0], cp1.shape[0], obstacles.shape[0]
    _frames(q, A, B, C, p0, rot, pos)
    _place(rot, pos, joint, p1, w1)
    _place(rot, pos, joint, p2, w2)
    _place(rot, pos, cjoint, cp1, c1)
    _place(rot, pos, cjoint, cp2, c2)
    for li in range(nL):  # environment: coarse link capsule, then each fitted capsule
        for n in range(nO):
            coarse_env[li, n] = (
                _segment_distance(c1[li], c2[li], obstacles[n, 0:3], obstacles[n, 3:6])
                - cradius[li]
                - obstacles[n, 6]
            )
    for ci in range(nC):
        for n in range(nO):
            d = coarse_env[link[ci], n]
            if d < thr:
                fine = (
                    _segment_distance(w1[ci], w2[ci], obstacles[n, 0:3], obstacles[n, 3:6])
                    - radius[ci]
                    - obstacles[n, 6]
                )
                d = max(fine, d)
            env[ci, n] = d
    for k in range(cpairs.shape[0]):  # self: coarse link pairs, then their capsule pairs
        a, b = cpairs[k, 0], cpairs[k, 1]
        coarse_self[k] = _segment_distance(c1[a], c2[a], c1[b], c2[b]) - cradius[a] - cradius[b]
    for k in range(sp_i.shape[0]):
        d = coarse_self[sp_lp[k]]
        if d < thr:
            fine = _segment_distance(w1[sp_i[k]], w2[sp_i[k]], w1[sp_j[k]], w2[sp_j[k]])
            d = max(fine - r_self[k], d)
        slf[k] = d
    nF1, nF2 = floor_p1.shape[0], floor_p2.shape[0]  # table: endpoints, tabulated upper arm
    for k in range(nF1):
        flr[k] = w1[floor_p1[k], 2] - r_floor[k]
    for k in range(nF2):
        flr[nF1 + k] = w2[floor_p2[k], 2] - r_floor[nF1 + k]
    G = lift.shape[0] - 1
    a = q[1] + math.pi  # the height is 2 pi-periodic in q2: wrapped onto the table's grid
    a = a - (2 * math.pi) * math.floor(a / (2 * math.pi))
    u = a * (G / (2 * math.pi))
    i0 = min(max(math.floor(u), 0.0), G - 1.0)
    w = u - i0
    i = int(i0)
    flr[nF1 + nF2] = lift[i] * (1 - w) + lift[i + 1] * w


@njit(cache=True)
def _buffers(nC, nL, nO, nP):
    return (
        np.empty((7, 3, 3)), np.empty((7, 3)), np.empty((nC, 3)), np.empty((nC, 3)),
        np.empty((nL, 3)), np.empty((nL, 3)), np.empty((nL, nO)), np.empty(nP),
    )  # fmt: skip


@njit(cache=True)
def _reasons(
    qs, lower, upper, A, B, C, p0, joint, p1, p2, radius, link, cjoint, cp1, cp2,
    cradius, cpairs, sp_i, sp_j, sp_lp, r_self, floor_p1, floor_p2, r_floor,
    lift, obstacles, tol, fine_below, first_only, reason, near, low_out,
) -> int:  # fmt: skip
    """Fill ``reason [M]`` (-1 valid, else index into REASONS), ``near [M]`` and
    ``low_out [M]`` (the smallest capsule lower bound, m) for the configurations
    ``qs [M, 6]``; a link pair's fitted capsules are measured where its broad-phase distance
    is below ``fine_below`` (>= ``tol``). A capsule failure is a near miss (``near``): the
    meshes decide it. With ``first_only`` stop after the first configuration that fails for
    certain (the joint limits) and return its index (else ``M``)."""
    nC, nO, nP = p1.shape[0], obstacles.shape[0], sp_i.shape[0]
    nF = floor_p1.shape[0] + floor_p2.shape[0]
    buf = _buffers(nC, cp1.shape[0], nO, cpairs.shape[0])
    env, slf, flr = np.empty((nC, nO)), np.empty(nP), np.empty(nF + 1)
    for m in range(qs.shape[0]):
        reason[m] = -1
        near[m] = False
        low_out[m] = np.inf
    for m in range(qs.shape[0]):
        q = qs[m]
        lim = False
        for k in range(6):
            if q[k] < lower[k] or q[k] > upper[k]:
                lim = True
        _config_distances(
            q, A, B, C, p0, joint, p1, p2, radius, link, cjoint, cp1, cp2, cradius, cpairs,
            sp_i, sp_j, sp_lp, r_self, floor_p1, floor_p2, r_floor, lift, obstacles,
            fine_below, *buf, env, slf, flr,
        )  # fmt: skip
        low = np.inf
        e_fail = s_fail = f_fail = False
        for ci in range(nC):
            for n in range(nO):
                d = env[ci, n]
                if d < tol:
                    e_fail = True
                low = min(low, d)
        for k in range(nP):
            if slf[k] < tol:
                s_fail = True
            low = min(low, slf[k])
        for k in range(nF + 1):
            if flr[k] < tol:
                f_fail = True
            low = min(low, flr[k])
        if lim:
            reason[m] = 0
        elif e_fail:
            reason[m] = 1
        elif s_fail:
            reason[m] = 2
        elif f_fail:
            reason[m] = 3
        near[m] = reason[m] > 0
        low_out[m] = low
        if first_only and reason[m] >= 0 and not near[m]:
            return m
    return qs.shape[0]


@njit(cache=True)
def _distances(
    qs, lower, upper, A, B, C, p0, joint, p1, p2, radius, link, cjoint, cp1, cp2,
    cradius, cpairs, sp_i, sp_j, sp_lp, r_self, floor_p1, floor_p2, r_floor,
    lift, obstacles, thr, env_out, self_out, floor_out,
) -> None:  # fmt: skip
    """:func:`_config_distances` of every configuration of ``qs [M, 6]`` into
    ``env_out [M, C, N]``, ``self_out [M, P]``, ``floor_out [M, F]``."""
    buf = _buffers(p1.shape[0], cp1.shape[0], obstacles.shape[0], cpairs.shape[0])
    for m in range(qs.shape[0]):
        _config_distances(
            qs[m], A, B, C, p0, joint, p1, p2, radius, link, cjoint, cp1, cp2, cradius,
            cpairs, sp_i, sp_j, sp_lp, r_self, floor_p1, floor_p2, r_floor, lift, obstacles,
            thr, *buf, env_out[m], self_out[m], floor_out[m],
        )  # fmt: skip


def _owned(a, dtype) -> np.ndarray:
    """``a`` as a writable C-contiguous array of ``dtype``, copied only where it is not: the
    kernels are compiled once, for these types (a read-only or strided view would compile
    another specialisation, seconds inside a user's call)."""
    return np.require(a, dtype=dtype, requirements=("C", "W"))


def _f64(a) -> np.ndarray:
    return _owned(a, np.float64)


def _i64(a) -> np.ndarray:
    return _owned(a, np.int64)


class FastCheck:
    """The compiled verdicts for one :class:`hatraj.robot.collision.CollisionModel`."""

    def __init__(self, collision) -> None:
        c, ch = collision.caps, collision.chain
        self.clearance = float(collision.cfg.clearance)
        self._static = (
            _f64(ch.lower),
            _f64(ch.upper),
            _f64(ch.A),
            _f64(ch.B),
            _f64(ch.C),
            _f64(ch.p0),
            _i64(c.joint),
            _f64(c.p1),
            _f64(c.p2),
            _f64(c.radius),
            _i64(c.link),
            _i64(c.coarse_joint),
            _f64(c.coarse_p1),
            _f64(c.coarse_p2),
            _f64(c.coarse_radius),
            _i64(c.coarse_pairs).reshape(-1, 2),
            _i64(collision._sp_i),
            _i64(collision._sp_j),
            _i64(c.self_pair_link_pair),
            _f64(collision._r_self),
            _i64(collision._floor_p1),
            _i64(collision._floor_p2),
            _f64(collision._r_floor),
            _f64(c.lift_floor),
        )
        self._no_obstacles = np.zeros((0, 7))
        self._n_caps = len(c.radius)
        self._n_self = len(collision._sp_i)
        self._n_floor = len(collision._floor_p1) + len(collision._floor_p2) + 1

    def reasons(
        self, q: np.ndarray, obstacles: np.ndarray | None = None, first_only: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(reason [M], near [M])`` for ``q [M, 6]`` against one obstacle set ``[N, 7]``;
        with ``first_only`` the configurations after the first certain failure are not
        checked and get its reason (conservative: never "valid" unchecked)."""
        reason, near, _ = self._run(q, obstacles, first_only, self.clearance)
        return reason, near

    def frames(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World frames of the base and joints 1..6 at ``q [M, 6]``: ``rot [M, 7, 3, 3]``,
        ``pos [M, 7, 3]`` (the values of :func:`hatraj.robot.kinematics.forward_kinematics`'s
        ``joint_rot`` / ``joint_pos``, compiled: ~1 us instead of ~0.7 ms a configuration)."""
        qs = _f64(q).reshape(-1, 6)
        rot = np.empty((len(qs), 7, 3, 3))
        pos = np.empty((len(qs), 7, 3))
        _frames_batch(qs, *self._static[2:6], rot, pos)
        return rot, pos

    def lower_bounds(
        self, q: np.ndarray, obstacles: np.ndarray | None = None, fine_below: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(reason [M], low [M])``: the verdicts and each configuration's smallest capsule
        distance (m; a lower bound of its mesh distance over every checked pair), with the
        fitted capsules measured wherever the broad phase is below ``max(fine_below,
        clearance)`` (the numpy :meth:`CollisionModel.distances` with that threshold)."""
        reason, _, low = self._run(q, obstacles, False, max(float(fine_below), self.clearance))
        return reason, low

    def distances(self, q: np.ndarray, obstacles: np.ndarray | None, threshold: float):
        """``(env [M, C, N], self [M, P], floor [M, F])`` of ``q [M, 6]`` against one
        obstacle set ``[N, 7]`` (or none: ``env [M, C, 0]``): the values of
        :meth:`CollisionModel.distances` with that ``threshold``, compiled."""
        qs = _f64(q).reshape(-1, 6)
        obs = self._no_obstacles if obstacles is None else _f64(obstacles).reshape(-1, 7)
        M = len(qs)
        env = np.empty((M, self._n_caps, len(obs)))
        slf = np.empty((M, self._n_self))
        flr = np.empty((M, self._n_floor))
        _distances(qs, *self._static, obs, float(threshold), env, slf, flr)
        return env, slf, flr

    def _run(self, q, obstacles, first_only: bool, fine_below: float):
        qs = _f64(q).reshape(-1, 6)
        obs = self._no_obstacles if obstacles is None else _f64(obstacles).reshape(-1, 7)
        reason = np.empty(len(qs), dtype=np.int64)
        near = np.empty(len(qs), dtype=np.bool_)
        low = np.empty(len(qs), dtype=np.float64)
        stop = _reasons(
            qs, *self._static, obs, self.clearance, fine_below, first_only,
            reason, near, low,
        )  # fmt: skip
        if stop < len(qs) - 1:
            reason[stop + 1 :] = reason[stop]
            near[stop + 1 :] = False
        return reason, near, low
