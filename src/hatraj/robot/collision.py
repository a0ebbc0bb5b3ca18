"""Capsule collision model of the UR5 + F/T sensor + plate, obstacles, table and self-collision.

This module is the single definition of a *valid* configuration, used by data generation,
evaluation and the planner: joints within [-pi, pi], and a clearance of at least
``collision.clearance`` metres to every obstacle capsule, between every non-adjacent robot
link pair, and above the table top (z = 0) for every capsule but the base and shoulder.

Everything is batched over a leading shape and works on numpy (validation) or torch
(differentiable guidance cost ``C(q)``) arrays. Obstacles are ``[..., N, 7]`` capsule features
``[p1, p2, radius]`` broadcastable against the configurations' leading shape, with an optional
boolean ``mask [..., N]`` (False = padding).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from hatraj.core.arrays import Array, const, xp
from hatraj.core.config import CollisionConfig
from hatraj.robot.geometry import (
    capsule_distance,
    cylinder_cover,
    fit_capsule_set,
    fit_enclosing_capsule,
)
from hatraj.robot.kinematics import FK, forward_kinematics
from hatraj.robot.ur5 import DOF, UR5, KinematicChain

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

# links resting on / just above the table: exempt from the table check
_FLOOR_EXEMPT = ("base_link", "shoulder_link")
_LIFT_JOINT = 2  # the upper arm's joint (shoulder lift): its table distance is tabulated
REASONS = ("joint_limits", "environment", "self", "floor")
_PATH_CHUNK = 8  # near misses along a path re-decided on the meshes this many at a time
_VERDICT_CHUNK = 48  # configurations of a dense path checked on the meshes at a time
_MESH_BIG = 1e3  # the mesh checker's distance of a configuration with no pair measured
_CLOSEST_CHUNK = 8  # configurations measured at a time, closest first (validity only)
_SUBSAMPLE = 8  # every this many configurations of a dense path looked at first (validity)


@dataclasses.dataclass(frozen=True, eq=False)
class RobotCapsules:
    """Robot capsules in their parent joint frames (joint 0 = base = world)."""

    names: tuple[str, ...]  # link name per capsule ("tool" for F/T sensor + plate)
    joint: np.ndarray  # [C] int, index into FK.joint_rot / joint_pos (0..6)
    p1: np.ndarray  # [C, 3] local endpoint
    p2: np.ndarray  # [C, 3]
    radius: np.ndarray  # [C]
    floor_idx: np.ndarray  # [F] capsule of each table-checked endpoint
    floor_end: np.ndarray  # [F] which endpoint (0 = p1, 1 = p2) is checked
    self_pairs: np.ndarray  # [P, 2] capsule index pairs checked for self-collision
    lift_floor: np.ndarray  # [G + 1] upper-arm mesh height lower bound (m) on a q2 grid
    link: np.ndarray  # [C] index of each capsule's link into ``link_names``
    link_names: tuple[str, ...]  # [L] links (+ "tool"), the broad phase's units
    coarse_joint: np.ndarray  # [L] one capsule per link enclosing its whole mesh: the
    coarse_p1: np.ndarray  # [L, 3]   broad phase (a lower bound of the mesh distance)
    coarse_p2: np.ndarray  # [L, 3]
    coarse_radius: np.ndarray  # [L]
    coarse_pairs: np.ndarray  # [Q, 2] link index pairs checked for self-collision
    self_pair_link_pair: np.ndarray  # [P] index into coarse_pairs of each capsule pair
    source: tuple = ()  # (robot digest, capsules_per_link, capsule_padding, mesh_max_edge)

    @property
    def links(self) -> tuple[str, ...]:
        """Distinct link names in capsule order."""
        return tuple(dict.fromkeys(self.names))


def self_collision_link_pairs(robot: UR5) -> list[tuple[str, str]]:
    """Link pairs checked for self-collision (the tool = F/T sensor + plate as ``"tool"``):
    links not adjacent in the chain and not disabled in the SRDF. The tool counts as part
    of ``wrist_3_link`` for adjacency, but is checked against the forearm and wrist 1 (the
    SRDF disables those pairs for the bare flange, which cannot reach them; a tool can)."""
    joints = {link: j for link, (j, _, _) in robot.link_meshes.items()}
    joints["tool"] = robot.model.frames[robot.model.getFrameId("tool0")].parentJoint
    names = list(joints)
    disabled = robot.srdf_disabled_pairs
    pairs = []
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            if abs(joints[a] - joints[b]) <= 1:
                continue  # same or adjacent link
            la = "wrist_3_link" if a == "tool" else a
            lb = "wrist_3_link" if b == "tool" else b
            tool_extra = "tool" in (a, b) and {la, lb} & {"forearm_link", "wrist_1_link"}
            if frozenset((la, lb)) in disabled and not tool_extra:
                continue
            pairs.append((a, b))
    return pairs


@functools.lru_cache(maxsize=8)
def _fitted_link_capsules(
    robot: UR5, count: int, padding: float, max_edge: float, cuts: tuple[float, ...]
) -> tuple[tuple[str, int, np.ndarray, np.ndarray, float], ...]:
    out = []
    for link, (joint, verts, tris) in robot.link_meshes.items():
        for a, b, r in fit_capsule_set(verts, tris, count, padding, max_edge, tuple(cuts)):
            out.append((link, joint, a, b, r))
    return tuple(out)


@functools.lru_cache(maxsize=8)
def _tool_cover(
    robot: UR5, radius: float, length: float, face: float, back: float, rim: int
) -> tuple[int, tuple[tuple[np.ndarray, np.ndarray, float], ...]]:
    """The F/T sensor + plate cylinder's capsule cover in its parent joint's frame:
    ``(joint, ((p1 [3], p2 [3], r), ...))`` (:func:`cylinder_cover` placed at ``tool0``)."""
    tool0 = robot.model.frames[robot.model.getFrameId("tool0")]
    R, p = tool0.placement.rotation, tool0.placement.translation
    caps = cylinder_cover(radius, length, face, back, rim)
    return int(tool0.parentJoint), tuple((R @ a + p, R @ b + p, r) for a, b, r in caps)


def tool_cover(robot: UR5) -> tuple[int, tuple[tuple[np.ndarray, np.ndarray, float], ...]]:
    """:func:`_tool_cover` of ``robot.cfg`` (``robot.tool_*``)."""
    c = robot.cfg
    return _tool_cover(
        robot,
        c.tool_radius,
        c.tool_length,
        c.tool_cover_face,
        c.tool_cover_back,
        c.tool_cover_rim,
    )


def _fit_source(robot: UR5, cfg: CollisionConfig) -> tuple:
    t = robot.cfg
    return (
        robot.digest,
        (t.tool_radius, t.tool_length, t.tool_cover_face, t.tool_cover_back, t.tool_cover_rim),
        cfg.capsules_per_link,
        cfg.capsule_padding,
        cfg.mesh_max_edge,
        tuple(cfg.fit_cuts),
    )


def build_robot_capsules(robot: UR5, cfg: CollisionConfig) -> RobotCapsules:
    """``collision.capsules_per_link`` capsules per UR5 link fitted to its collision mesh
    (their union contains every mesh triangle, + ``collision.capsule_padding``), and the
    cover of the F/T sensor + plate cylinder (tool0 -> EE, radius ``robot.tool_radius``;
    :func:`tool_cover`), all named ``"tool"``.

    Table check: every capsule endpoint but those of the base and shoulder links, and but
    the upper-arm endpoints that can never come within the clearance of the table (the
    shoulder-lift axis is at a fixed height, so a point at distance rho from it never gets
    lower than that height - rho). Self-collision: every capsule pair of the link pairs of
    :func:`self_collision_link_pairs`.
    """
    fitted = _fitted_link_capsules(
        robot,
        cfg.capsules_per_link,
        cfg.capsule_padding,
        cfg.mesh_max_edge,
        tuple(cfg.fit_cuts),
    )
    names = [f[0] for f in fitted]
    joints = [f[1] for f in fitted]
    p1s = [f[2] for f in fitted]
    p2s = [f[3] for f in fitted]
    radii = [f[4] for f in fitted]
    tool_joint, cover = tool_cover(robot)
    for a, b, r in cover:
        names.append("tool")
        joints.append(tool_joint)
        p1s.append(a)
        p2s.append(b)
        radii.append(r)

    link_pairs = {frozenset(p) for p in self_collision_link_pairs(robot)}
    pairs = [
        (i, j)
        for i in range(len(names))
        for j in range(i + 1, len(names))
        if frozenset((names[i], names[j])) in link_pairs
    ]
    floor_idx, floor_end = [], []
    for i, n in enumerate(names):
        if n in _FLOOR_EXEMPT or joints[i] == _LIFT_JOINT:
            continue  # the upper arm is checked on its mesh through lift_floor
        for e in (0, 1):
            floor_idx.append(i)
            floor_end.append(e)
    return RobotCapsules(
        names=tuple(names),
        joint=np.asarray(joints, dtype=np.int64),
        p1=np.asarray(p1s),
        p2=np.asarray(p2s),
        radius=np.asarray(radii),
        floor_idx=np.asarray(floor_idx, dtype=np.int64),
        floor_end=np.asarray(floor_end, dtype=np.int64),
        self_pairs=np.asarray(pairs, dtype=np.int64).reshape(-1, 2),
        lift_floor=lift_floor_table(robot, cfg.mesh_max_edge),
        source=_fit_source(robot, cfg),
        **_coarse(robot, names, pairs, cfg),
    )


def _coarse(
    robot: UR5, names: list[str], pairs: list[tuple[int, int]], cfg: CollisionConfig
) -> dict[str, object]:
    """The broad phase: one capsule per link around its whole collision mesh (for the tool,
    around its whole cover), link pairs, and the capsule -> link maps."""
    link_names = tuple(dict.fromkeys(names))
    index = {n: i for i, n in enumerate(link_names)}
    joints, p1s, p2s, radii = [], [], [], []
    for n in link_names:
        if n == "tool":  # encloses every cover segment, then grows by the largest radius
            tool_joint, cover = tool_cover(robot)
            ends = np.concatenate([np.stack([a, b]) for a, b, _ in cover])
            a, b, r = fit_enclosing_capsule(ends, max(c[2] for c in cover))
            joints.append(tool_joint)
            p1s.append(a)
            p2s.append(b)
            radii.append(r)
            continue
        joint, verts, _ = robot.link_meshes[n]
        a, b, r = fit_enclosing_capsule(verts, cfg.capsule_padding)
        joints.append(joint)
        p1s.append(a)
        p2s.append(b)
        radii.append(r)
    link_pairs = [(index[a], index[b]) for a, b in self_collision_link_pairs(robot)]
    lp_index = {lp: k for k, lp in enumerate(link_pairs)}
    fine_lp = [lp_index[(index[names[i]], index[names[j]])] for i, j in pairs]
    return {
        "link": np.array([index[n] for n in names], dtype=np.int64),
        "link_names": link_names,
        "coarse_joint": np.asarray(joints, dtype=np.int64),
        "coarse_p1": np.asarray(p1s),
        "coarse_p2": np.asarray(p2s),
        "coarse_radius": np.asarray(radii),
        "coarse_pairs": np.asarray(link_pairs, dtype=np.int64).reshape(-1, 2),
        "self_pair_link_pair": np.asarray(fine_lp, dtype=np.int64),
    }


def lift_floor_table(robot: UR5, tolerance: float) -> np.ndarray:
    """Lower bound of the upper-arm mesh's height above the table on a uniform grid of the
    shoulder-lift angle q2 over [-pi, pi] (``[G + 1]`` m).

    The shoulder pan rotates about the world z axis, so the upper arm's height depends on q2
    alone, and a mesh's lowest point is one of its vertices: the table values are exact.
    Linear interpolation between grid points is made conservative by subtracting
    ``1.5 * rho_max * step`` (rho_max: the farthest vertex from the lift axis), with the
    grid fine enough that this is at most ``tolerance / 10``.
    """
    chain = robot.chain
    if not np.allclose(chain.axis[0], [0.0, 0.0, 1.0]):
        raise ValueError("the shoulder-pan joint must rotate about the world z axis")
    _, verts, _ = robot.link_meshes["upper_arm_link"]
    axis = chain.axis[_LIFT_JOINT - 1]
    rho = float(np.linalg.norm(verts - (verts @ axis)[:, None] * axis, axis=1).max())
    G = math.ceil(2 * math.pi * 1.5 * rho / (0.1 * tolerance))
    q = np.zeros((G + 1, DOF))
    q[:, _LIFT_JOINT - 1] = np.linspace(-math.pi, math.pi, G + 1)
    fk = forward_kinematics(chain, q)
    R, o = fk.joint_rot[:, _LIFT_JOINT], fk.joint_pos[:, _LIFT_JOINT]
    z = (verts @ R[:, 2, :].T).T + o[:, 2:3]  # [G + 1, V] world heights of every vertex
    return z.min(1) - 1.5 * rho * (2 * math.pi / G)


@dataclasses.dataclass
class Distances:
    """Signed distances (m): ``env [..., C, N]`` (padding = +inf in numpy, large in torch),
    ``self [..., P]``, ``floor [..., F]`` (height above the table of each checked endpoint's
    sphere)."""

    env: Array
    self: Array
    floor: Array


def _np(idx: Array) -> np.ndarray:
    """Index array as numpy (for indexing numpy constants)."""
    return idx.cpu().numpy() if hasattr(idx, "cpu") else np.asarray(idx)


def _like(a: np.ndarray, like: Array) -> Array:
    """Integer numpy index ``a`` as an index of ``like``'s kind and device."""
    if isinstance(like, np.ndarray):
        return a
    import torch

    return torch.as_tensor(a, device=like.device)


def _sel(x: Array, idx: np.ndarray, dim: int) -> Array:
    """``x`` indexed by the integer array ``idx`` along ``dim`` (torch: ``index_select``,
    whose backward is a fast ``index_add`` instead of an accumulating ``index_put``)."""
    if isinstance(x, np.ndarray):
        return np.take(x, idx, axis=dim)
    import torch

    return x.index_select(dim, torch.as_tensor(idx, device=x.device))


def _flat_index(shape: tuple[int, ...], idx: tuple) -> Array:
    """Row-major flat index of the multi-index ``idx`` (one index array per leading dim of
    ``shape``)."""
    if not isinstance(idx[0], np.ndarray):
        flat = idx[0]
        for dim, i in zip(shape[1 : len(idx)], idx[1:]):
            flat = flat * dim + i
        return flat
    return np.ravel_multi_index(idx, shape[: len(idx)])


def _take(x: Array, idx: tuple) -> Array:
    """``x[idx]`` for a multi-index over x's leading ``len(idx)`` dims, as a flat gather
    (in torch ``index_select``, whose backward is a fast ``index_add``; advanced indexing
    backpropagates through a slow accumulating ``index_put``)."""
    n = len(idx)
    flat = _flat_index(tuple(x.shape), idx)
    rows = x.reshape(-1, *x.shape[n:])
    return rows[flat] if isinstance(rows, np.ndarray) else rows.index_select(0, flat)


def _put(x: Array, idx: tuple, values: Array) -> Array:
    """``x`` with ``x[idx] = values`` (a copy: differentiable in torch)."""
    flat = _flat_index(tuple(x.shape), idx)
    if not isinstance(x, np.ndarray):
        return x.reshape(-1).index_copy(0, flat, values.to(x.dtype)).reshape(x.shape)
    out = x.copy()
    out.reshape(-1)[flat] = values
    return out


def interpolate_segment(q1: np.ndarray, q2: np.ndarray, resolution: float) -> np.ndarray:
    """Configurations ``[n + 1, 6]`` from q1 to q2 (both included), steps <= resolution rad."""
    n = max(1, math.ceil(float(np.max(np.abs(q2 - q1))) / resolution))
    s = np.linspace(0.0, 1.0, n + 1)[:, None]
    return q1 + s * (q2 - q1)


class CollisionModel:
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

    def _lift_floor(self, q: Array) -> Array:
        """Upper-arm mesh height above the table ``[..., 1]`` (m), interpolated from
        :func:`lift_floor_table` (piecewise linear in q2, differentiable in torch)."""
        m = xp(q)
        table = const(self.caps.lift_floor, q)
        G = self.caps.lift_floor.shape[0] - 1
        u = (m.clip(q[..., _LIFT_JOINT - 1], -math.pi, math.pi) + math.pi) * (G / (2 * math.pi))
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

    # ---- validity (numpy, compiled) ------------------------------------------------------
    @functools.cached_property
    def fast(self):
        """The compiled verdicts (:class:`hatraj.robot.fast_check.FastCheck`) of this model."""
        from hatraj.robot.fast_check import FastCheck

        return FastCheck(self)

    def invalid_reason(
        self, q: np.ndarray, obstacles: np.ndarray | None = None, first_only: bool = False
    ) -> np.ndarray:
        """Per configuration ``q [..., 6]``: index into :data:`REASONS` of the first failed
        check, or -1 when valid. Checks joint limits, environment, self, then table.

        The one verdict of the project (with ``collision.exact_check``): the meshes'. The
        capsules enclose the meshes, so a configuration they clear is valid; every capsule
        failure is re-decided on the meshes (:meth:`MeshChecker.verdict`), so IK, OMPL's
        validity and motion checks, start sampling and the strict path checks all accept
        exactly the configurations the meshes accept (where several checks fail on the
        meshes, the reason is the first the mesh verdict finds). Without ``exact_check`` the
        capsules decide everywhere. ``first_only``: only the first failure in (flattened)
        order must be exact, as for a path; later entries may stay conservative (never
        "valid" where unchecked).

        One obstacle set ``[N, 7]`` (or none): the compiled per-configuration verdicts
        (:mod:`hatraj.robot.fast_check`); per-configuration obstacle sets ``[..., N, 7]``:
        the batched numpy code (:meth:`reference_reason`), the same definition."""
        q = np.asarray(q, dtype=float)
        if q.shape[-1] != DOF:
            raise ValueError(f"q must be [..., {DOF}], got {q.shape}")
        lead = q.shape[:-1]
        qf = q.reshape(-1, DOF)
        if obstacles is None or np.ndim(obstacles) <= 2:
            reason, near = self.fast.reasons(qf, obstacles, first_only)
        else:
            reason, near = self.reference_reason(q, obstacles)
        if self.cfg.exact_check and near.any():
            reason = self._resolve_near_misses(qf, obstacles, lead, reason, near, first_only)
        return reason.reshape(lead)

    def reference_reason(
        self, q: np.ndarray, obstacles: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The capsules' verdicts, batched in numpy, flattened: ``(reason [M], near [M])``
        for ``q [..., 6]`` (``near``: a failure the meshes must re-decide, see
        :meth:`invalid_reason`)."""
        q = np.asarray(q, dtype=float)
        lead = q.shape[:-1]
        lim = ~np.all((q >= self.lower) & (q <= self.upper), axis=-1)
        d = self.distances(q, obstacles)
        tol = self.cfg.clearance
        env = (d.env < tol).any(axis=(-1, -2)) if d.env.shape[-1] else np.zeros_like(lim)
        slf = (d.self < tol).any(-1)
        flr = (d.floor < tol).any(-1)
        reason = np.full(lead, -1, dtype=np.int64)
        for k, bad in reversed(list(enumerate((lim, env, slf, flr)))):
            reason = np.where(bad, k, reason)
        near = reason > 0  # a capsule failure: the meshes decide it
        return reason.reshape(-1), near.reshape(-1)

    def _resolve_near_misses(
        self,
        qf: np.ndarray,
        obstacles: np.ndarray | None,
        lead: tuple[int, ...],
        reason: np.ndarray,
        near: np.ndarray,
        first_only: bool = False,
    ) -> np.ndarray:
        """``reason [M]`` with the near misses ``near [M]`` of ``qf [M, 6]`` replaced by the
        meshes' verdict; with ``first_only`` only those before the first certain failure,
        in chunks, stopping at the first that the meshes confirm."""
        out = reason.copy()
        idx = np.nonzero(near)[0]
        if first_only:
            certain = np.nonzero((out >= 0) & ~near)[0]
            if len(certain):
                idx = idx[idx < certain[0]]
        if obstacles is None or np.ndim(obstacles) <= 2:
            chunk = _PATH_CHUNK if first_only else max(len(idx), 1)
            for c in range(0, len(idx), chunk):
                i = idx[c : c + chunk]
                out[i] = self.exact.verdict(qf[i], obstacles)
                if first_only and (out[i] >= 0).any():
                    bad = np.nonzero(out >= 0)[0]
                    out[bad[0] :] = np.where(out[bad[0] :] >= 0, out[bad[0] :], out[bad[0]])
                    break
            return out
        obs = np.broadcast_to(obstacles, (*lead, *np.shape(obstacles)[-2:]))
        obs = obs.reshape(-1, *obs.shape[-2:])
        for i in idx:  # per-configuration obstacle sets
            out[i] = self.exact.verdict(qf[i][None], obs[i])[0]
        return out

    def is_valid(self, q: np.ndarray, obstacles: np.ndarray | None = None) -> np.ndarray | bool:
        """Valid configuration(s): bool for ``q [6]``, bool array ``[...]`` for ``[..., 6]``."""
        ok = self.invalid_reason(q, obstacles) < 0
        return bool(ok) if np.ndim(ok) == 0 else ok

    def segment_reason(
        self, q1: np.ndarray, q2: np.ndarray, obstacles: np.ndarray | None = None
    ) -> int:
        """First failure reason (index into REASONS) along the straight joint-space segment
        q1 -> q2, densely interpolated at ``collision.resolution``; -1 when valid."""
        qs = interpolate_segment(np.asarray(q1, float), np.asarray(q2, float), self.cfg.resolution)
        r = self.invalid_reason(qs, obstacles, first_only=True)
        bad = np.nonzero(r >= 0)[0]
        return int(r[bad[0]]) if len(bad) else -1

    def is_segment_valid(
        self, q1: np.ndarray, q2: np.ndarray, obstacles: np.ndarray | None = None
    ) -> bool:
        """Straight joint-space segment valid at every interpolated configuration."""
        return self.segment_reason(q1, q2, obstacles) < 0

    def trajectory_reason(self, traj: np.ndarray, obstacles: np.ndarray | None = None) -> int:
        """First failure reason over all segments of ``traj [T, 6]`` (dense); -1 when valid."""
        traj = np.asarray(traj, dtype=float)
        if traj.ndim != 2 or traj.shape[1] != DOF:
            raise ValueError(f"traj must be [T, {DOF}], got {traj.shape}")
        qs = self.densify(traj[None])[0]
        r = self.invalid_reason(qs, obstacles, first_only=True)
        bad = np.nonzero(r >= 0)[0]
        return int(r[bad[0]]) if len(bad) else -1

    def densify(self, trajs: np.ndarray) -> np.ndarray:
        """``trajs [B, T, 6]`` -> ``[B, S, 6]``: every segment subdivided so that no joint moves
        more than ``collision.resolution`` between consecutive configurations (the same
        subdivision count ``S`` for the whole batch, set by its largest step)."""
        trajs = np.asarray(trajs, dtype=float)
        steps = np.abs(np.diff(trajs, axis=1)).max()
        n = max(1, math.ceil(float(steps) / self.cfg.resolution))
        s = (np.arange(n) / n)[None, None, :, None]
        seg = trajs[:, :-1, None, :] + s * (trajs[:, 1:, None, :] - trajs[:, :-1, None, :])
        seg = seg.reshape(trajs.shape[0], -1, DOF)
        return np.concatenate([seg, trajs[:, -1:, :]], axis=1)

    def trajectories_valid(
        self, trajs: np.ndarray, obstacles: np.ndarray | None = None
    ) -> np.ndarray:
        """Strict validity of each trajectory of ``trajs [B, T, 6]`` -> ``[B]`` bool."""
        dense = self.densify(trajs)
        return (self.invalid_reason(dense, obstacles) < 0).all(-1)

    # ---- verdicts (exact meshes when collision.exact_check) ----------------------------
    @functools.cached_property
    def exact(self):
        """The :class:`hatraj.robot.mesh_check.MeshChecker` of this robot (built on first use)."""
        from hatraj.robot.mesh_check import MeshChecker

        return MeshChecker(self)

    def trajectories_verdict(
        self, trajs: np.ndarray, obstacles: np.ndarray | None = None, first: bool = True
    ) -> np.ndarray:
        """Strict verdict for each of ``trajs [B, T, 6]`` -> ``[B]`` int: index into
        :data:`REASONS` of the first failure along the dense interpolation, or -1 (valid).

        With ``collision.exact_check`` the verdict is the meshes' (capsules as pre-filter),
        and the trajectory may start inside the clearance margin: a leading run of
        configurations that are collision-free (mesh distance > 0) but closer than the
        clearance is accepted, provided the trajectory then leaves the margin and never
        re-enters it. Without it, the capsules decide at the full clearance everywhere.
        ``first=False``: the same valid / invalid verdict, but an invalid trajectory may
        report a failure other than its first (the meshes measure the configurations the
        capsules find closest first, so an invalid path is usually found at once)."""
        trajs = np.asarray(trajs, dtype=float)
        if trajs.ndim != 3 or trajs.shape[-1] != DOF:
            raise ValueError(f"trajs must be [B, T, {DOF}], got {trajs.shape}")
        out = np.full(len(trajs), -1, dtype=np.int64)
        if len(trajs) == 0:
            return out
        for b in range(len(trajs)):  # each densified on its own: verdicts never depend on
            dense = self.densify(trajs[b : b + 1])[0]  # which other candidates are checked
            if not self.cfg.exact_check:
                r = self.invalid_reason(dense, obstacles)
                bad = np.nonzero(r >= 0)[0]
                out[b] = r[bad[0]] if len(bad) else -1
                continue
            out[b] = self._exact_path_verdict(dense, obstacles, first)
        return out

    def _exact_path_verdict(
        self, dense: np.ndarray, obstacles: np.ndarray | None, first: bool = True
    ) -> int:
        """The meshes' verdict on the configurations ``dense [M, 6]`` of one path, in order,
        :data:`_VERDICT_CHUNK` at a time, stopping at the first certain failure (the same
        verdict as checking all of them: each configuration's mesh verdict is its own).

        The compiled capsule verdicts (:attr:`fast`) go first: a configuration the capsules
        clear is mesh-valid (they enclose the meshes), so only the capsule failures are
        decided on the meshes. A path may start inside the clearance margin (a start near
        the table, the robot itself or a person): the leading run of configurations within
        the margin is accepted while they are collision-free and their mesh distance never
        decreases by more than ``collision.margin_slack`` (the path leaves the margin, as
        MoveIt lets a plan leave a start in contact); after it the path must never re-enter.
        ``first=False`` with a start the capsules clear (no margin run to accept): those
        configurations are decided closest first, any failure ends."""
        obs = None if obstacles is None else np.asarray(obstacles, float)
        if obs is not None and obs.ndim != 2:
            raise ValueError(f"obstacles must be [N, 7] for a path, got {obs.shape}")
        if not first:
            # a quick look first: the closest of every _SUBSAMPLE-th configuration on the
            # meshes (an invalid path usually fails there), then every configuration
            sub = np.arange(0, len(dense), _SUBSAMPLE)
            capsule_reason, low = self.fast.lower_bounds(dense[sub], obs)
            # a start the capsules do not clear but the meshes do: no margin run to accept,
            # so the closest-first search decides (the start itself counts as clear)
            start_clear = capsule_reason[0] < 0 or (
                capsule_reason[0] > 0 and self.exact.verdict(dense[:1], obs)[0] < 0
            )
            capsule_reason[0] = -1 if start_clear else capsule_reason[0]
            if capsule_reason[0] < 0:
                if (capsule_reason == 0).any():
                    return 0
                rows = np.nonzero(capsule_reason > 0)[0]
                rows = sub[rows[np.argsort(low[rows], kind="stable")][:_CLOSEST_CHUNK]]
                if len(rows):
                    reason = self.exact.verdict(dense[rows], obs)
                    bad = np.nonzero(reason >= 0)[0]
                    if len(bad):
                        return int(reason[bad[0]])
            capsule_reason, low = self.fast.lower_bounds(dense, obs)
            capsule_reason[0] = -1 if start_clear else capsule_reason[0]
            if capsule_reason[0] < 0:
                if (capsule_reason == 0).any():
                    return 0
                rows = np.nonzero(capsule_reason > 0)[0]
                rows = rows[np.argsort(low[rows], kind="stable")]
                for c in range(0, len(rows), _CLOSEST_CHUNK):
                    reason = self.exact.verdict(dense[rows[c : c + _CLOSEST_CHUNK]], obs)
                    bad = np.nonzero(reason >= 0)[0]
                    if len(bad):
                        return int(reason[bad[0]])
                return -1
        else:
            capsule_reason, _ = self.fast.reasons(dense, obs)
        slack = self.cfg.margin_slack
        left = False  # has the path left the clearance margin yet?
        first_reason = -1  # reason of configuration 0 while the path has not left it
        prev = -math.inf  # mesh distance of the margin run's last configuration so far
        for c in range(0, len(dense), _VERDICT_CHUNK):
            cr = capsule_reason[c : c + _VERDICT_CHUNK]
            reason = np.where(cr == 0, 0, -1)
            rows = np.nonzero(cr > 0)[0]
            if left:  # only the verdicts matter now
                if len(rows):
                    reason[rows] = self.exact.verdict(dense[c : c + _VERDICT_CHUNK][rows], obs)
                idx = np.nonzero(reason >= 0)[0]
                if len(idx):
                    return int(reason[idx[0]])
                continue
            distance = np.full(len(cr), _MESH_BIG)
            if len(rows):
                v = self.exact.check(dense[c : c + _VERDICT_CHUNK][rows], obs)
                reason[rows], distance[rows] = v.reason, v.distance
            bad = reason >= 0
            clear = np.nonzero(~bad)[0]
            end = clear[0] if len(clear) else len(bad)
            if c == 0 and end > 0:
                first_reason = int(reason[0])
            # leading margin run: collision-free, not a joint-limit failure, not closing in
            run = distance[:end]
            before = np.concatenate([[prev], run[:-1]])
            ok = (reason[:end] > 0) & (run > 0.0) & (run >= before - slack)
            lead_bad = np.nonzero(~ok)[0]
            if len(lead_bad):
                return int(reason[lead_bad[0]])
            if end:
                prev = float(run[-1])
            if not len(clear):
                continue
            left = True
            bad[:end] = False
            idx = np.nonzero(bad)[0]
            if len(idx):
                return int(reason[idx[0]])
        return -1 if left else first_reason

    # ---- differentiable constraint cost (torch or numpy) -----------------------------
    def cost(self, q: Array, obstacles: Array | None = None, mask: Array | None = None) -> Array:
        """Constraint cost ``C(q) [...]`` per configuration (m^2): squared hinge
        ``relu(margin - d)^2`` summed over environment pairs, plus ``self_weight`` times the
        self-collision sum and ``floor_weight`` times the table sum, ``margin`` =
        ``collision.cost_margin``. Sum over the horizon for a trajectory cost."""
        m = xp(q)
        if m is not np and q.requires_grad and m.is_grad_enabled():
            return self._cost_active(q, obstacles, mask)
        d = self.distances(q, obstacles, mask)
        mg = self.cfg.cost_margin

        def hinge(x: Array) -> Array:
            h = m.clip(mg - x, 0.0, None)
            return (h * h).sum(-1)

        total = self.cfg.self_weight * hinge(d.self) + self.cfg.floor_weight * hinge(d.floor)
        if d.env.shape[-1] > 0:
            total = total + hinge(d.env.reshape(*d.env.shape[:-2], -1))
        return total

    @functools.cached_property
    def _cost_blocks(self) -> tuple[list, list]:
        """Per broad-phase link pair ``(k, i [P_k], j [P_k], r_i + r_j [P_k])`` of its
        capsule pairs, and per link ``(l, capsules [C_l])`` (the cost's dense blocks)."""
        c = self.caps
        pairs = []
        for k in range(len(c.coarse_pairs)):
            sel = np.nonzero(c.self_pair_link_pair == k)[0]
            if len(sel):
                pairs.append((k, self._sp_i[sel], self._sp_j[sel], self._r_self[sel]))
        links = [(lk, np.nonzero(c.link == lk)[0]) for lk in range(len(c.link_names))]
        return pairs, links

    def _cost_active(self, q, obstacles=None, mask=None):
        """:meth:`cost` for a torch ``q`` that needs a gradient: the same value and gradient
        (up to float rounding), measured in dense blocks where the broad phase is close.

        A pair whose link capsules are at least ``collision.cost_margin`` apart adds
        nothing to the cost nor to its gradient (its distance is at least that); for each
        link pair (self) or link-obstacle pair (environment) the configurations where they
        are closer are gathered once, and their capsule pairs measured as one block, each
        the larger of its capsule and link distances (as :meth:`distances` reports)."""
        import torch

        c, mg = self.caps, self.cfg.cost_margin
        pairs, links = self._cost_blocks
        lead = tuple(q.shape[:-1])
        qf = q.reshape(-1, DOF)
        fk = forward_kinematics(self.chain, qf)
        R, o = fk.joint_rot, fk.joint_pos  # [n, 7, 3, 3], [n, 7, 3]

        def world(joints: np.ndarray, local: np.ndarray) -> Array:  # -> [n, K, 3]
            j = torch.as_tensor(joints, device=q.device)
            Rj, oj = R.index_select(1, j), o.index_select(1, j)
            return torch.einsum("nkab,kb->nka", Rj, const(local, q)) + oj

        p1, p2 = world(c.joint, c.p1), world(c.joint, c.p2)  # [n, C, 3]
        cp1, cp2 = world(c.coarse_joint, c.coarse_p1), world(c.coarse_joint, c.coarse_p2)
        r, cr = const(c.radius, q), const(c.coarse_radius, q)
        total = q.new_zeros(qf.shape[0])

        def hinge(d: Array) -> Array:
            h = (mg - d).clamp_min(0.0)
            return h * h

        # self-collision: per link pair, the close configurations, all its capsule pairs
        ci, cj = c.coarse_pairs[:, 0], c.coarse_pairs[:, 1]
        with torch.no_grad():
            d_cs = capsule_distance(
                cp1[:, ci], cp2[:, ci], cr[ci], cp1[:, cj], cp2[:, cj], cr[cj]
            )  # [n, Q]
        for k, i, j, rij in pairs:
            rows = torch.nonzero(d_cs[:, k] < mg)[:, 0]
            if not len(rows):
                continue
            a, b = int(ci[k]), int(cj[k])
            coarse = capsule_distance(
                cp1[rows, a], cp2[rows, a], cr[a], cp1[rows, b], cp2[rows, b], cr[b]
            )  # [m]
            ti, tj = torch.as_tensor(i, device=q.device), torch.as_tensor(j, device=q.device)
            P1, P2 = p1.index_select(0, rows), p2.index_select(0, rows)
            fine = capsule_distance(
                P1.index_select(1, ti),
                P2.index_select(1, ti),
                0.0,
                P1.index_select(1, tj),
                P2.index_select(1, tj),
                const(rij, q),
            )  # [m, P_k]
            h = hinge(torch.maximum(fine, coarse[:, None])).sum(-1)
            total = total.index_add(0, rows, self.cfg.self_weight * h)
        # table top: every term (cheap)
        z = torch.cat([p1[:, self._floor_p1, 2], p2[:, self._floor_p2, 2]], -1)
        d_floor = torch.cat([z - const(self._r_floor, q), self._lift_floor(qf)], -1)
        total = total + self.cfg.floor_weight * hinge(d_floor).sum(-1)
        # environment: per (configuration, link, obstacle) close pair, the link's capsules
        if obstacles is not None and obstacles.shape[-2] > 0:
            N = obstacles.shape[-2]
            ob = torch.broadcast_to(obstacles, (*lead, N, 7)).reshape(-1, N, 7)
            with torch.no_grad():
                d_ce = capsule_distance(
                    cp1[:, :, None],
                    cp2[:, :, None],
                    cr[:, None],
                    ob[:, None, :, 0:3],
                    ob[:, None, :, 3:6],
                    ob[:, None, :, 6],
                )  # [n, L, N]
                near = d_ce < mg
                if mask is not None:
                    mk = torch.broadcast_to(mask, (*lead, N)).reshape(-1, N)
                    near = near & mk[:, None, :]
            for lk, caps_l in links:
                rows, obs_i = torch.nonzero(near[:, lk], as_tuple=True)
                if not len(rows):
                    continue
                o_ = ob[rows, obs_i]  # [m, 7]
                coarse = capsule_distance(
                    cp1[rows, lk], cp2[rows, lk], cr[lk], o_[:, 0:3], o_[:, 3:6], o_[:, 6]
                )  # [m]
                tl = torch.as_tensor(caps_l, device=q.device)
                fine = capsule_distance(
                    p1[rows][:, tl],
                    p2[rows][:, tl],
                    r[tl],
                    o_[:, None, 0:3],
                    o_[:, None, 3:6],
                    o_[:, None, 6],
                )  # [m, C_l]
                h = hinge(torch.maximum(fine, coarse[:, None])).sum(-1)
                total = total.index_add(0, rows, h)
        return total.reshape(lead)
