"""The UR5's collision meshes for coal: each link's BVH (the STL of ``example-robot-data``), its
convex hull and vertices, the F/T sensor + plate as a coal cylinder, obstacles as coal
capsules, the table as the half-space z <= 0; placed at a configuration by the compiled joint
frames, with the capsule lower bounds of every checked link pair and the bounded pair
distances the verdicts of :mod:`hatraj.robot.mesh_check` are made of.
"""

from __future__ import annotations

from typing import Any

import coal
import numpy as np

from hatraj.robot.capsules import _FLOOR_EXEMPT, Distances, self_collision_link_pairs

__all__ = ["MeshGeometry"]


_BIG = 1e3
# a pair a mesh's convex hull clears by this much more than the clearance is clear on the
# mesh too (the hull encloses it; the margin covers GJK's tolerance, so the hull never
# clears a pair the mesh itself would fail)
_HULL_SLACK = 1e-6


class _GroupMin:
    """The smallest value of each group of columns: ``out[:, g] = min(out[:, g], values[:,
    k] for k with group[k] == g)`` (``values [M, K, ...]``, ``out [M, G, ...]``); the result
    of ``np.minimum.at`` at a fraction of its cost (one gather and one ``reduceat``)."""

    def __init__(self, group: np.ndarray) -> None:
        group = np.asarray(group, dtype=np.int64)
        self.order = np.argsort(group, kind="stable")
        sorted_group = group[self.order]
        self.starts = np.nonzero(np.r_[True, sorted_group[1:] != sorted_group[:-1]])[0]
        self.groups = sorted_group[self.starts]

    def __call__(self, values: np.ndarray, out: np.ndarray) -> None:
        if values.shape[1] == 0:
            return
        low = np.minimum.reduceat(values[:, self.order], self.starts, axis=1)
        out[:, self.groups] = np.minimum(out[:, self.groups], low)


class _Frames:
    """The world frames ``R [G, 3, 3]``, ``p [G, 3]`` of one configuration's meshes, each
    made a ``coal.Transform3s`` when first asked for (``frames[g]``): a verdict asks for a
    few of them, and building every one cost as much as the tests."""

    __slots__ = ("R", "made", "p")

    def __init__(self, R: np.ndarray, p: np.ndarray) -> None:
        self.R, self.p = R, p
        self.made: list[coal.Transform3s | None] = [None] * len(R)

    def __len__(self) -> int:
        return len(self.made)

    def __getitem__(self, g: int) -> coal.Transform3s:
        tf = self.made[g]
        if tf is None:
            tf = self.made[g] = coal.Transform3s(self.R[g], self.p[g])
        return tf

    def __iter__(self):
        return (self[g] for g in range(len(self.made)))


class MeshGeometry:
    """The meshes of one capsule model's robot, placed, bounded and measured pair by pair."""

    def __init__(self, collision: Any) -> None:
        """``collision``: the :class:`hatraj.robot.collision.CollisionModel` whose robot,
        capsules, config and compiled checks this reads (not imported: the mesh check sits
        below the model, which builds it)."""
        self.collision = collision
        robot = collision.robot
        self.links: list[str] = []
        self.joints: list[int] = []
        self.geoms: list[coal.CollisionGeometry] = []
        self.local: list[tuple[np.ndarray, np.ndarray]] = []  # (R, p) in the joint frame
        # per mesh link: its convex hull (a coal Convex, for lower bounds) and its vertices
        # (the table distance of a mesh is its lowest vertex's height); None for primitives
        self.hulls: list[coal.ConvexBase | None] = []
        self.vertices: list[np.ndarray | None] = []
        for go in robot.collision_model.geometryObjects:
            if not hasattr(go.geometry, "vertices"):
                continue  # primitive placeholders (the URDF's ee_link box), as link_meshes
            if not np.allclose(go.meshScale, 1.0):
                raise ValueError(f"{go.name}: scaled collision meshes are not supported")
            self.links.append(robot.model.frames[go.parentFrame].name)
            self.joints.append(int(go.parentJoint))
            self.geoms.append(go.geometry)
            self.local.append((go.placement.rotation.copy(), go.placement.translation.copy()))
            self.vertices.append(np.ascontiguousarray(go.geometry.vertices(), dtype=float))
            self.hulls.append(_convex_hull(go.geometry))
        # F/T sensor + plate: a cylinder along tool0's z from the flange (coal cylinders lie
        # along their local z, centred at the origin)
        caps = collision.caps
        tool0 = robot.model.frames[robot.model.getFrameId("tool0")]
        length = max(float(robot.cfg.tool_length), 1e-6)
        R0, p0 = tool0.placement.rotation, tool0.placement.translation
        self.links.append("tool")
        self.joints.append(int(tool0.parentJoint))
        self.geoms.append(coal.Cylinder(float(robot.cfg.tool_radius), length))
        self.hulls.append(None)
        self.vertices.append(None)
        self.local.append((R0.copy(), p0 + R0 @ np.array([0.0, 0.0, 0.5 * length])))
        self._local_R = np.stack([R for R, _ in self.local])  # [G, 3, 3]
        self._local_p = np.stack([p for _, p in self.local])  # [G, 3]
        index = {n: i for i, n in enumerate(self.links)}
        self.self_pairs = [(index[a], index[b]) for a, b in self_collision_link_pairs(robot)]
        self.floor_links = [i for i, n in enumerate(self.links) if n not in _FLOOR_EXEMPT]
        self._table = coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0)
        self._identity = coal.Transform3s()
        self._req = coal.DistanceRequest()
        self._obs_key: bytes | None = None
        self._obs_geoms: list[tuple[coal.Capsule, coal.Transform3s]] = []
        self._res = coal.DistanceResult()
        # capsule -> link index, for the capsule lower bounds per link pair
        self._cap_link = np.array([index[n] for n in caps.names])
        L = len(self.links)
        sp = caps.self_pairs
        la, lb = self._cap_link[sp[:, 0]], self._cap_link[sp[:, 1]]
        self._self_pair_id = np.array(
            [self.self_pairs.index((min(a, b), max(a, b))) for a, b in zip(la, lb)]
        )
        if any(a > b for a, b in self.self_pairs):
            raise AssertionError("self pairs must be ordered")
        fl = self._cap_link[
            caps.floor_idx[
                np.concatenate(
                    [np.nonzero(caps.floor_end == 0)[0], np.nonzero(caps.floor_end == 1)[0]]
                )
            ]
        ]
        # link of each table distance, in Distances.floor order (the tabulated upper arm last)
        self._floor_cap_link = np.append(fl, index["upper_arm_link"])
        self._n_links = L
        self._env_min = _GroupMin(self._cap_link)
        self._self_min = _GroupMin(self._self_pair_id)
        self._floor_min = _GroupMin(self._floor_cap_link)

    def _obstacles(self, obs: np.ndarray) -> list[tuple[coal.Capsule, coal.Transform3s]]:
        """coal capsules of ``obs [N, 7]``, kept for the last obstacle set (a planner checks
        thousands of configurations against one scene)."""
        key = obs.tobytes()
        if self._obs_key != key:
            self._obs_key, self._obs_geoms = key, _obstacle_geoms(obs)
        return self._obs_geoms

    # ---- pair distances on the meshes ----------------------------------------------------
    def _transforms(self, q: np.ndarray) -> list[_Frames]:
        """Each mesh's world frame at ``q [M, 6]`` (the compiled joint frames), a
        :class:`_Frames` per configuration."""
        rot, pos = self.collision.fast.frames(q)
        Rj = rot[:, self.joints]  # [M, G, 3, 3]
        R = Rj @ self._local_R  # [M, G, 3, 3]
        p = (Rj @ self._local_p[..., None])[..., 0] + pos[:, self.joints]  # [M, G, 3]
        return [_Frames(R[m], p[m]) for m in range(len(q))]

    def _dist(self, g1, t1, g2, t2) -> float:
        self._res.clear()
        return float(coal.distance(g1, t1, g2, t2, self._req, self._res))

    def capsule_links(self) -> np.ndarray:
        """``[C]``: the mesh link index of each robot capsule."""
        return self._cap_link.copy()

    # ---- verdicts ------------------------------------------------------------------------
    def _hit_tests(self, tol: float):
        """``(hit, mesh_hit)`` at the clearance ``tol`` (m): ``hit(g1, t1, g2, t2)``, a
        ``coal.collide`` with ``tol`` as its security margin (true exactly where the distance
        is below it); ``mesh_hit(a, t_a, g2, t2, b=-1)``, ``hit`` of link ``a`` and link
        ``b`` (or the geometry ``g2``) tested first on the meshes' convex hulls (GJK, ~10x
        cheaper than a mesh's BVH): a pair the hulls clear is clear on the meshes (they
        enclose them), so only the others are tested on the meshes."""
        req = coal.CollisionRequest()
        req.security_margin = tol
        req.num_max_contacts = 1
        req_hull = coal.CollisionRequest()
        req_hull.security_margin = tol + _HULL_SLACK
        req_hull.num_max_contacts = 1
        res = coal.CollisionResult()

        def hit(g1, t1, g2, t2) -> bool:
            res.clear()
            return bool(coal.collide(g1, t1, g2, t2, req, res))

        def mesh_hit(a: int, ta, g2, t2, b: int = -1) -> bool:
            ha, hb = self.hulls[a], (self.hulls[b] if b >= 0 else None)
            if ha is not None or hb is not None:
                res.clear()
                ga = ha if ha is not None else self.geoms[a]
                gb = hb if hb is not None else g2
                if not coal.collide(ga, ta, gb, t2, req_hull, res):
                    return False
            return hit(self.geoms[a], ta, g2, t2)

        return hit, mesh_hit

    def _table_hit(self, a: int, tf: coal.Transform3s, tol: float, hit) -> bool:
        """Is link ``a`` (at ``tf``) closer than ``tol`` to the table top? A mesh's table
        distance is its lowest vertex's height (below 0: in the table); a primitive's is
        ``hit``'s (a ``coal.collide`` with the clearance as margin)."""
        verts = self.vertices[a]
        if verts is None:
            return hit(self.geoms[a], tf, self._table, self._identity)
        R, p = tf.getRotation(), tf.getTranslation()
        return float((verts @ R[2] + p[2]).min()) < tol

    def _lower_bounds(
        self, q: np.ndarray, obs: np.ndarray, d: Distances | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The capsule lower bounds of the mesh distances at ``q [M, 6]``, per link pair:
        ``env [M, L, N]``, ``self [M, P]`` (link pairs), ``floor [M, L]`` (m; 1e3 where no
        capsule of the pair is measured)."""
        if d is None:  # the compiled capsule distances (the values of ``distances``)
            cfg = self.collision.cfg
            thr = max(cfg.clearance, cfg.cost_margin)
            d = Distances(*self.collision.fast.distances(q, obs if len(obs) else None, thr))
        M, L = len(q), self._n_links
        env_lb = np.full((M, L, len(obs)), _BIG)
        if len(obs):
            self._env_min(d.env, env_lb)
        self_lb = np.full((M, len(self.self_pairs)), _BIG)
        self._self_min(d.self, self_lb)
        floor_lb = np.full((M, L), _BIG)
        self._floor_min(d.floor, floor_lb)
        return env_lb, self_lb, floor_lb

    def _bounded_distance(self, a: int, b: int, g2, t2, tf, tol: float) -> float:
        """Distance of link ``a`` to link ``b`` (``b >= 0``), to the table (``g2`` the
        half-space) or to an obstacle ``g2`` at ``t2``, at the link frames ``tf``: exact
        wherever it is below ``tol``, else a lower bound of at least ``tol``. A mesh's table
        distance is its lowest vertex's height (exact; coal's penetration depth below the
        table top); a pair with a mesh is first measured
        on the mesh's convex hull (GJK, a lower bound) and on the mesh only when that is
        below ``tol``."""
        if g2 is self._table:
            verts = self.vertices[a]
            if verts is None:
                return self._dist(self.geoms[a], tf[a], self._table, self._identity)
            R, p = tf[a].getRotation(), tf[a].getTranslation()
            lowest = float((verts @ R[2] + p[2]).min())
            if lowest >= 0.0:  # below the table top: coal's penetration depth instead
                return lowest
            return self._dist(self.geoms[a], tf[a], self._table, self._identity)
        if b >= 0:
            g2, t2 = self.geoms[b], tf[b]
        ha, hb = self.hulls[a], (self.hulls[b] if b >= 0 else None)
        if ha is not None or hb is not None:
            lower = self._dist(
                ha if ha is not None else self.geoms[a], tf[a], hb if hb is not None else g2, t2
            )
            if lower >= tol:
                return lower
        return self._dist(self.geoms[a], tf[a], g2, t2)


def _convex_hull(mesh) -> coal.ConvexBase:
    """The convex hull of a coal BVH mesh (qhull), as a coal convex shape."""
    mesh.buildConvexHull(False, "Qt")
    return mesh.convex


def _obstacle_geoms(obs: np.ndarray) -> list[tuple[coal.Capsule, coal.Transform3s]]:
    out = []
    for c in obs:
        a, b, r = c[:3], c[3:6], float(c[6])
        length = float(np.linalg.norm(b - a))
        axis = (b - a) / length if length > 1e-12 else np.array([0.0, 0.0, 1.0])
        out.append((coal.Capsule(r, length), coal.Transform3s(_rotation_to(axis), 0.5 * (a + b))))
    return out


def _rotation_to(z: np.ndarray) -> np.ndarray:
    """A rotation whose third column is the unit vector ``z``."""
    z = z / np.linalg.norm(z)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)
