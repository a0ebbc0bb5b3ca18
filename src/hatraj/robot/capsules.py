"""The UR5's capsule model: capsules fitted to the collision meshes (per link, with the F/T
sensor + plate cylinder and its cover), the self-collision pairs, the broad-phase capsules,
the upper arm's tabulated table height, and the array helpers of the distance kernels.

Pure geometry, no verdict: :mod:`hatraj.robot.collision` computes distances and the cost
from it, :mod:`hatraj.robot.validity` decides validity, :mod:`hatraj.robot.mesh_check` and
:mod:`hatraj.robot.fast_check` (compiled) read the same capsules.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from hatraj.core.arrays import Array
from hatraj.core.config import CollisionConfig
from hatraj.robot.geometry import (
    cylinder_cover,
    fit_capsule_set,
    fit_enclosing_capsule,
)
from hatraj.robot.kinematics import forward_kinematics
from hatraj.robot.ur5 import DOF, UR5

__all__ = [
    "REASONS",
    "Distances",
    "RobotCapsules",
    "build_robot_capsules",
    "interpolate_segment",
    "lift_floor_table",
    "self_collision_link_pairs",
    "tool_cover",
]

# links resting on / just above the table: exempt from the table check
_FLOOR_EXEMPT = ("base_link", "shoulder_link")
_LIFT_JOINT = 2  # the upper arm's joint (shoulder lift): its table distance is tabulated
REASONS = ("joint_limits", "environment", "self", "floor")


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
