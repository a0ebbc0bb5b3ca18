"""Capsule collision model of the UR5 + F/T sensor + plate: distances to obstacles, the table
and itself, and the differentiable constraint cost ``C(q)``; validity (the one verdict of
the project) is :mod:`hatraj.robot.validity`, mixed in, and the capsules themselves are
:mod:`hatraj.robot.capsules`.

Everything is batched over a leading shape and works on numpy (validation) or torch
(differentiable guidance cost ``C(q)``) arrays. Obstacles are ``[..., N, 7]`` capsule features
``[p1, p2, radius]`` broadcastable against the configurations' leading shape, with an optional
boolean ``mask [..., N]`` (False = padding).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from hatraj.core.arrays import Array, const, xp
from hatraj.core.config import CollisionConfig
from hatraj.robot.capsules import (
    REASONS,
    Distances,
    RobotCapsules,
    _fit_source,
    _like,
    _np,
    _put,
    _sel,
    _take,
    build_robot_capsules,
    interpolate_segment,
    self_collision_link_pairs,
    tool_cover,
)
from hatraj.robot.geometry import capsule_distance
from hatraj.robot.kinematics import FK, forward_kinematics
from hatraj.robot.ur5 import DOF, UR5, KinematicChain
from hatraj.robot.validity import Verdicts

__all__ = [
    "REASONS",
    "CollisionModel",
    "Distances",
    "RobotCapsules",
    "build_robot_capsules",
    "interpolate_segment",
    "self_collision_link_pairs",
    "tool_cover",
]

_LIFT_JOINT = 2  # the upper arm's joint (shoulder lift): its table distance is tabulated


class CollisionModel(Verdicts):
    """Distances, validity and the constraint cost ``C(q)`` for one robot capsule model."""

    def __init__(
        self, robot: UR5, cfg: CollisionConfig, caps: RobotCapsules | None = None
    ) -> None:
        """``caps``: capsules fitted before (:func:`build_robot_capsules`, e.g. by a parent
        process) for this robot and ``collision`` config; fitted here when None."""
        self.robot = robot
        self.cfg = cfg
        self.chain: KinematicChain = robot.chain
        if caps is not None and caps.source != _fit_source(robot, cfg):
            raise ValueError(
                "caps were fitted for another robot or collision.capsules_per_link / "
                "capsule_padding / mesh_max_edge; omit caps to fit them here"
            )
        self.caps = build_robot_capsules(robot, cfg) if caps is None else caps
        c = self.caps
        self._sp_i, self._sp_j = c.self_pairs[:, 0].copy(), c.self_pairs[:, 1].copy()
        self._r_self = c.radius[self._sp_i] + c.radius[self._sp_j]
        self._floor_p1 = c.floor_idx[c.floor_end == 0].copy()
        self._floor_p2 = c.floor_idx[c.floor_end == 1].copy()
        self._r_floor = np.concatenate([c.radius[self._floor_p1], c.radius[self._floor_p2]])

    @property
    def lower(self) -> np.ndarray:
        return self.chain.lower

    @property
    def upper(self) -> np.ndarray:
        return self.chain.upper

    def box(self, half_range: float) -> tuple[np.ndarray, np.ndarray]:
        """The joint limits cut to ``[-half_range, half_range]`` (rad) per joint:
        ``(lower [6], upper [6])``, the box a sampler draws in or searches."""
        return np.maximum(self.lower, -half_range), np.minimum(self.upper, half_range)

    def _lift_floor(self, q: Array) -> Array:
        """Upper-arm mesh height above the table ``[..., 1]`` (m), interpolated from
        :func:`lift_floor_table` (piecewise linear in q2, differentiable in torch; the height
        is 2 pi-periodic in q2, so an angle past +-pi is wrapped onto the table's grid)."""
        m = xp(q)
        table = const(self.caps.lift_floor, q)
        G = self.caps.lift_floor.shape[0] - 1
        a = q[..., _LIFT_JOINT - 1] + math.pi
        a = a - (2 * math.pi) * m.floor(a / (2 * math.pi))  # [0, 2 pi); exact inside it
        u = a * (G / (2 * math.pi))
        i0 = m.clip(m.floor(u), 0, G - 1)
        w = u - i0
        i0 = i0.long() if m is not np else i0.astype(np.int64)
        h = table[i0] * (1 - w) + table[i0 + 1] * w
        return h[..., None]

    # ---- geometry ----------------------------------------------------------------------
    def capsules_world(self, q: Array, fk: FK | None = None) -> tuple[Array, Array]:
        """World endpoints ``(p1, p2)``, each ``[..., C, 3]``, of the robot capsules at q."""
        fk = forward_kinematics(self.chain, q) if fk is None else fk
        c = self.caps
        R = _sel(fk.joint_rot, c.joint, -3)  # [..., C, 3, 3]
        o = _sel(fk.joint_pos, c.joint, -2)
        p1 = (R * const(c.p1, q)[:, None, :]).sum(-1) + o
        p2 = (R * const(c.p2, q)[:, None, :]).sum(-1) + o
        return p1, p2

    def coarse_capsules_world(self, q: Array) -> tuple[Array, Array]:
        """World endpoints ``(p1, p2)``, each ``[..., L, 3]``, of each link's single
        mesh-enclosing (broad-phase) capsule at q (radii ``caps.coarse_radius``)."""
        return self._coarse_world(q, forward_kinematics(self.chain, q))

    def robot_capsule_features(self, q: Array) -> Array:
        """Robot capsules as 7-D features ``[..., C, 7]`` (for plots and exports)."""
        m = xp(q)
        p1, p2 = self.capsules_world(q)
        r = m.zeros_like(p1[..., :1]) + const(self.caps.radius, q)[:, None]
        return m.concatenate([p1, p2, r], axis=-1)

    def distances(
        self,
        q: Array,
        obstacles: Array | None = None,
        mask: Array | None = None,
        threshold: float | None = None,
    ) -> Distances:
        """Signed distances at ``q [..., 6]`` to ``obstacles [..., N, 7]`` (see module doc).

        Broad phase first: each link's single mesh-enclosing capsule (``caps.coarse_*``);
        a capsule pair is measured only where its links' coarse distance is below
        ``threshold`` (default: the larger of the clearance and the cost margin), and
        reported as the larger of the two lower bounds. Elsewhere the coarse distance
        stands in (it is >= threshold, so no verdict and no cost term depends on it)."""
        if q.shape[-1] != DOF:
            raise ValueError(f"q must be [..., {DOF}], got {tuple(q.shape)}")
        m = xp(q)
        c = self.caps
        thr = max(self.cfg.clearance, self.cfg.cost_margin) if threshold is None else threshold
        fk = forward_kinematics(self.chain, q)
        p1, p2 = self.capsules_world(q, fk)
        cp1, cp2 = self._coarse_world(q, fk)
        lead = tuple(q.shape[:-1])
        # self-collision: coarse link pairs, then the capsule pairs of the close ones
        cr = const(c.coarse_radius, q)
        ci, cj = c.coarse_pairs[:, 0], c.coarse_pairs[:, 1]
        d_cs = capsule_distance(
            _sel(cp1, ci, -2),
            _sel(cp2, ci, -2),
            cr[ci],
            _sel(cp1, cj, -2),
            _sel(cp2, cj, -2),
            cr[cj],
        )
        d_self = _sel(d_cs, c.self_pair_link_pair, -1)
        idx = m.where(d_self < thr)
        if len(idx[-1]):
            pi, pj = self._sp_i[_np(idx[-1])], self._sp_j[_np(idx[-1])]
            lead_idx = idx[:-1]
            ii, jj = (*lead_idx, _like(pi, q)), (*lead_idx, _like(pj, q))
            fine = capsule_distance(
                _take(p1, ii),
                _take(p2, ii),
                0.0,
                _take(p1, jj),
                _take(p2, jj),
                const(self._r_self, q)[idx[-1]],
            )
            d_self = _put(d_self, idx, m.maximum(fine, _take(d_self, idx)))
        # table top (cheap: every endpoint, plus the tabulated upper arm)
        z = m.concatenate(
            [_sel(p1[..., 2], self._floor_p1, -1), _sel(p2[..., 2], self._floor_p2, -1)],
            axis=-1,
        )
        d_floor = m.concatenate([z - const(self._r_floor, q), self._lift_floor(q)], axis=-1)
        # environment
        if obstacles is None or obstacles.shape[-2] == 0:
            d_env = m.zeros_like(p1[..., :, :0]) + 1.0  # [..., C, 0]
        else:
            if obstacles.shape[-1] != 7:
                raise ValueError(f"obstacles must be [..., N, 7], got {tuple(obstacles.shape)}")
            N = obstacles.shape[-2]
            ob = obstacles[..., None, :, :]  # [..., 1, N, 7]
            d_ce = capsule_distance(
                cp1[..., :, None, :],
                cp2[..., :, None, :],
                cr[:, None],
                ob[..., 0:3],
                ob[..., 3:6],
                ob[..., 6],
            )  # [..., L, N]
            d_env = _sel(d_ce, c.link, -2)  # [..., C, N]
            if mask is not None:
                full_mask = m.broadcast_to(mask[..., None, :], tuple(d_env.shape))
                idx = m.where((d_env < thr) & full_mask)
            else:
                idx = m.where(d_env < thr)
            if len(idx[-1]):
                obs_full = m.broadcast_to(obstacles, (*lead, N, 7))
                lead_idx, ci_, ni = idx[:-2], idx[-2], idx[-1]
                o = obs_full[(*lead_idx, ni)]
                fine = capsule_distance(
                    _take(p1, (*lead_idx, ci_)),
                    _take(p2, (*lead_idx, ci_)),
                    const(c.radius, q)[ci_],
                    o[..., 0:3],
                    o[..., 3:6],
                    o[..., 6],
                )
                d_env = _put(d_env, idx, m.maximum(fine, _take(d_env, idx)))
            if mask is not None:
                big = 1e3
                d_env = m.where(mask[..., None, :], d_env, big + 0.0 * d_env)
        return Distances(env=d_env, self=d_self, floor=d_floor)

    def _coarse_world(self, q: Array, fk: FK) -> tuple[Array, Array]:
        """World endpoints ``(p1, p2)``, each ``[..., L, 3]``, of the broad-phase capsules."""
        c = self.caps
        R = _sel(fk.joint_rot, c.coarse_joint, -3)
        o = _sel(fk.joint_pos, c.coarse_joint, -2)
        p1 = (R * const(c.coarse_p1, q)[:, None, :]).sum(-1) + o
        p2 = (R * const(c.coarse_p2, q)[:, None, :]).sum(-1) + o
        return p1, p2

    def clearance(
        self, q: Array, obstacles: Array | None = None, mask: Array | None = None
    ) -> Array:
        """Smallest signed distance over environment, self and table ``[...]`` (m)."""
        m = xp(q)
        d = self.distances(q, obstacles, mask)
        parts = [d.self.min(-1), d.floor.min(-1)]
        if d.env.shape[-1] > 0:
            parts.append(d.env.reshape(*d.env.shape[:-2], -1).min(-1))
        out = parts[0]
        for p in parts[1:]:
            out = m.minimum(out, p)
        return out

    def cost(self, q: Array, obstacles: Array | None = None, mask: Array | None = None) -> Array:
        """Constraint cost ``C(q) [...]`` per configuration (m^2): squared hinge
        ``relu(margin - d)^2`` summed over environment pairs, plus ``self_weight`` times the
        self-collision sum and ``floor_weight`` times the table sum, ``margin`` =
        ``collision.cost_margin``. Sum over the horizon for a trajectory cost.

        One implementation, compiled (:mod:`hatraj.robot.fast_cost`, the distances of the
        verdicts' kernels): a torch ``q`` gets its value in its dtype and device and, where
        it needs one, the analytic gradient (:class:`~hatraj.robot.fast_cost.CompiledCost`)."""
        from hatraj.robot.fast_cost import CompiledCost, cost_and_gradient

        if q.shape[-1] != DOF:
            raise ValueError(f"q must be [..., {DOF}], got {tuple(q.shape)}")
        if obstacles is not None and obstacles.shape[-1] != 7:
            raise ValueError(f"obstacles must be [..., N, 7], got {tuple(obstacles.shape)}")
        if xp(q) is np:
            obs = None if obstacles is None else np.asarray(obstacles, float)
            return cost_and_gradient(self, q, obs, mask)[0]
        return CompiledCost.apply(q, self, obstacles, mask)

    @functools.cached_property
    def _cost_static(self) -> tuple:
        """The compiled cost's fixed arguments (:func:`hatraj.robot.fast_cost.cost_static`)."""
        from hatraj.robot.fast_cost import cost_static

        return cost_static(self)
