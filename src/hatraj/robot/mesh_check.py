"""Exact validity on the UR5's real collision meshes (coal), with the capsules as pre-filter.

The fast capsule model (:mod:`hatraj.robot.collision`) encloses every mesh triangle, so a capsule
distance is a lower bound of the mesh distance of the same link pair. A verdict here is the
mesh verdict: a (configuration, pair) whose capsule distance already meets the clearance is
accepted without coal; only the remaining pairs are measured on the meshes with
``coal.distance`` (BVH of each link's collision STL from ``example-robot-data``; the F/T
sensor + plate as a coal cylinder, flat face and all; obstacles as coal capsules; the table
as the half-space z <= 0). Pairs: robot links vs every obstacle, the self-collision link pairs of
:func:`hatraj.robot.collision.self_collision_link_pairs`, every link but the base and shoulder vs
the table.

Where it is used: every verdict (:meth:`MeshChecker.verdict` re-decides each capsule
failure of :meth:`hatraj.robot.collision.CollisionModel.invalid_reason`: IK filtering,
OMPL's states and motions, start sampling, the strict path checks), and the distances
reported (:meth:`MeshChecker.check`: the start check, clearances, failure messages). The
guidance cost uses the capsules alone (:mod:`hatraj.robot.fast_cost`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import coal
import numpy as np

from hatraj.robot.capsules import (
    _FLOOR_EXEMPT,
    REASONS,
    Distances,
    self_collision_link_pairs,
)
from hatraj.robot.ur5 import DOF

__all__ = ["MeshChecker", "MeshVerdict"]

_BIG = 1e3
# a pair a mesh's convex hull clears by this much more than the clearance is clear on the
# mesh too (the hull encloses it; the margin covers GJK's tolerance, so the hull never
# clears a pair the mesh itself would fail)
_HULL_SLACK = 1e-6


@dataclasses.dataclass
class MeshVerdict:
    """Per configuration of ``q [M, 6]``: ``distance [M]`` the smallest signed distance (m)
    over the pairs that the capsules could not clear (``+inf``-like ``1e3`` when all were
    cleared by the capsules), ``reason [M]`` the index into :data:`REASONS` of the first
    failed check at ``clearance`` (-1 = valid), and ``closest [M]`` the pair name of that
    smallest distance (``""`` if none)."""

    distance: np.ndarray
    reason: np.ndarray
    closest: list[str]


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


class MeshChecker:
    """Exact mesh distances and validity for one capsule model's robot."""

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

    def pair_distances(
        self, q: np.ndarray, obstacles: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """Every checked pair's mesh distance at ``q [M, 6]`` (no pre-filter; for tests and
        reports): ``{"link|obstacle k" | "link|link" | "link|table": [M]}`` in m."""
        q = np.atleast_2d(np.asarray(q, float))
        obs = np.zeros((0, 7)) if obstacles is None else np.asarray(obstacles, float)
        tfs = self._transforms(q)
        out: dict[str, list[float]] = {}
        for tf in tfs:
            for i, (g, t) in enumerate(zip(self.geoms, tf)):
                for k, (og, ot) in enumerate(self._obstacles(obs)):
                    out.setdefault(f"{self.links[i]}|obstacle {k}", []).append(
                        self._dist(g, t, og, ot)
                    )
            for a, b in self.self_pairs:
                d = self._dist(self.geoms[a], tf[a], self.geoms[b], tf[b])
                out.setdefault(f"{self.links[a]}|{self.links[b]}", []).append(d)
            for i in self.floor_links:
                d = self._dist(self.geoms[i], tf[i], self._table, self._identity)
                out.setdefault(f"{self.links[i]}|table", []).append(d)
        return {k: np.asarray(v) for k, v in out.items()}

    def capsule_obstacle_distances(
        self, q: np.ndarray, obstacles: np.ndarray, pairs: np.ndarray
    ) -> np.ndarray:
        """``[K]`` mesh distances (m) at ``q [6]`` of the ``pairs [K, 2]`` (robot capsule,
        obstacle index): the link mesh that capsule belongs to (the tool's cylinder for its
        cover) to the obstacle capsule ``obstacles[k] [7]`` (the exact separation a capsule
        distance bounds from below)."""
        tf = self._transforms(np.asarray(q, float).reshape(1, -1))[0]
        obs = self._obstacles(np.asarray(obstacles, float).reshape(-1, 7))
        out = np.empty(len(pairs))
        for i, (c, k) in enumerate(np.asarray(pairs, dtype=np.int64).reshape(-1, 2)):
            link = int(self._cap_link[c])
            out[i] = self._dist(self.geoms[link], tf[link], *obs[k])
        return out

    def min_distance(
        self, q: np.ndarray, obstacles: np.ndarray | None = None, below: float = 0.05
    ) -> float:
        """The smallest mesh distance (m) over the configurations ``q [M, 6]`` (within the
        joint limits) and their checked pairs, where it is below ``below``; else a value of
        at least ``below``: the smallest of :meth:`check`'s distances at that clearance,
        without measuring every configuration. Branch and bound over (configuration, pair):
        visited in increasing capsule bound, each first bounded on the convex hulls (GJK),
        measured on the meshes only while it can still undercut the smallest distance found."""
        q = np.atleast_2d(np.asarray(q, float))
        obs = np.zeros((0, 7)) if obstacles is None else np.asarray(obstacles, float)
        env_lb, self_lb, floor_lb = self._lower_bounds(q, obs)
        lim = ~np.all((q >= self.collision.lower) & (q <= self.collision.upper), axis=-1)
        env_lb[lim], self_lb[lim], floor_lb[lim] = _BIG, _BIG, _BIG
        me, ie, ke = np.nonzero(env_lb < below)
        ms, ps = np.nonzero(self_lb < below)
        mf, lf = np.nonzero(floor_lb < below)
        bound = np.concatenate([env_lb[me, ie, ke], self_lb[ms, ps], floor_lb[mf, lf]])
        if not len(bound):
            return _BIG
        kind = np.repeat([1, 2, 3], [len(me), len(ms), len(mf)])
        m_all = np.concatenate([me, ms, mf])
        a_all = np.concatenate([ie, [self.self_pairs[p][0] for p in ps], lf]).astype(int)
        b_all = np.concatenate([ke, [self.self_pairs[p][1] for p in ps], lf]).astype(int)
        obs_geoms = self._obstacles(obs)
        frames: dict[int, _Frames] = {}
        best = _BIG
        for e in np.argsort(bound, kind="stable"):
            tol = min(best, below)
            if bound[e] >= tol:
                break  # sorted: no later pair can undercut it either
            m, a, b = int(m_all[e]), int(a_all[e]), int(b_all[e])
            if m not in frames:
                frames[m] = self._transforms(q[m : m + 1])[0]
            tf = frames[m]
            if kind[e] == 3:
                d = self._bounded_distance(a, -1, self._table, None, tf, tol)
            elif kind[e] == 2:
                d = self._bounded_distance(a, b, None, None, tf, tol)
            else:
                d = self._bounded_distance(a, -1, *obs_geoms[b], tf, tol)
            best = min(best, d)
        return best

    def capsule_links(self) -> np.ndarray:
        """``[C]``: the mesh link index of each robot capsule."""
        return self._cap_link.copy()

    # ---- verdicts ------------------------------------------------------------------------
    def check(
        self,
        q: np.ndarray,
        obstacles: np.ndarray | None = None,
        clearance: float | None = None,
        capsule_distances: Distances | None = None,
    ) -> MeshVerdict:
        """Mesh verdict for ``q [M, 6]`` at ``clearance`` (default ``collision.clearance``).

        Joint limits first; then each link pair whose capsule lower bound is below the
        clearance is measured on the meshes (environment, then self, then table).
        ``capsule_distances``: the capsule model's :class:`Distances` at ``q`` (each
        ``[M, ...]``) when the caller has them already."""
        q = np.atleast_2d(np.asarray(q, float))
        if q.ndim != 2 or q.shape[1] != DOF:
            raise ValueError(f"q must be [M, {DOF}], got {q.shape}")
        tol = self.collision.cfg.clearance if clearance is None else float(clearance)
        obs = np.zeros((0, 7)) if obstacles is None else np.asarray(obstacles, float)
        M = len(q)
        env_lb, self_lb, floor_lb = self._lower_bounds(q, obs, capsule_distances)
        lim = ~np.all((q >= self.collision.lower) & (q <= self.collision.upper), axis=-1)
        distance = np.full(M, _BIG)
        closest = [""] * M
        reason = np.where(lim, 0, -1)
        need = (env_lb < tol).any((1, 2)) | (self_lb < tol).any(1) | (floor_lb < tol).any(1)
        obs_geoms = self._obstacles(obs)
        rows = np.nonzero(need & ~lim)[0]
        if len(rows):
            tfs = self._transforms(q[rows])
        for r, m in enumerate(rows):
            tf = tfs[r]
            checks = []  # (reason, pair name, link a, link b or -1, geometry b, its frame)
            for i, k in zip(*np.nonzero(env_lb[m] < tol)):
                og, ot = obs_geoms[k]
                checks.append((1, f"{self.links[i]}|obstacle {k}", i, -1, og, ot))
            for p in np.nonzero(self_lb[m] < tol)[0]:
                a, b = self.self_pairs[p]
                checks.append((2, f"{self.links[a]}|{self.links[b]}", a, b, None, None))
            for i in np.nonzero(floor_lb[m] < tol)[0]:
                checks.append((3, f"{self.links[i]}|table", i, -1, self._table, None))
            for why, name, a, b, g2, t2 in checks:
                dist = self._bounded_distance(a, b, g2, t2, tf, tol)
                if dist < distance[m]:
                    distance[m], closest[m] = dist, name
                if dist < tol and reason[m] < 0:
                    reason[m] = why
        return MeshVerdict(distance=distance, reason=reason, closest=closest)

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

    def margin_check(self, q: np.ndarray, obstacles: np.ndarray | None = None) -> MeshVerdict:
        """:meth:`check` at ``collision.clearance`` where only the distances below it matter
        (a path's leading run inside the margin): the same ``reason``, and the same
        ``distance`` wherever it is below the clearance (elsewhere a value of at least it).
        A configuration's pairs are measured smallest capsule bound first; a pair whose
        bound cannot beat the smallest distance so far is only tested against the clearance
        (``coal.collide``, as :meth:`verdict`), and only while it could still set an earlier
        reason (environment, self, table)."""
        q = np.atleast_2d(np.asarray(q, float))
        if q.ndim != 2 or q.shape[1] != DOF:
            raise ValueError(f"q must be [M, {DOF}], got {q.shape}")
        tol = self.collision.cfg.clearance
        obs = np.zeros((0, 7)) if obstacles is None else np.asarray(obstacles, float)
        M = len(q)
        env_lb, self_lb, floor_lb = self._lower_bounds(q, obs)
        lim = ~np.all((q >= self.collision.lower) & (q <= self.collision.upper), axis=-1)
        distance = np.full(M, _BIG)
        closest = [""] * M
        reason = np.where(lim, 0, -1)
        need = (env_lb < tol).any((1, 2)) | (self_lb < tol).any(1) | (floor_lb < tol).any(1)
        rows = np.nonzero(need & ~lim)[0]
        if not len(rows):
            return MeshVerdict(distance=distance, reason=reason, closest=closest)
        hit, mesh_hit = self._hit_tests(tol)
        obs_geoms = self._obstacles(obs)
        tfs = self._transforms(q[rows])
        for r, m in enumerate(rows):
            tf = tfs[r]
            checks = []  # (bound, reason, pair name, link a, link b or -1, geometry b, frame)
            for i, k in zip(*np.nonzero(env_lb[m] < tol)):
                og, ot = obs_geoms[k]
                checks.append((env_lb[m, i, k], 1, f"{self.links[i]}|obstacle {k}", i, -1, og, ot))
            for p in np.nonzero(self_lb[m] < tol)[0]:
                a, b = self.self_pairs[p]
                checks.append((self_lb[m, p], 2, f"{self.links[a]}|{self.links[b]}", a, b, None,
                               None))  # fmt: skip
            for i in np.nonzero(floor_lb[m] < tol)[0]:
                checks.append((floor_lb[m, i], 3, f"{self.links[i]}|table", i, -1, self._table,
                               None))  # fmt: skip
            order = np.argsort([c[0] for c in checks], kind="stable")
            why_m = 99
            for c in order:
                bound, why, name, a, b, g2, t2 = checks[c]
                if bound < distance[m]:
                    dist = self._bounded_distance(a, b, g2, t2, tf, tol)
                    if dist < distance[m]:
                        distance[m], closest[m] = dist, name
                    if dist < tol:
                        why_m = min(why_m, why)
                elif why < why_m:
                    if g2 is self._table:
                        failed = self._table_hit(a, tf[a], tol, hit)
                    elif b >= 0:
                        failed = mesh_hit(a, tf[a], self.geoms[b], tf[b], b)
                    else:
                        failed = mesh_hit(a, tf[a], g2, t2)
                    if failed:
                        why_m = why
            if why_m < 99:
                reason[m] = why_m
        return MeshVerdict(distance=distance, reason=reason, closest=closest)

    def verdict(
        self, q: np.ndarray, obstacles: np.ndarray | None = None, clearance: float | None = None
    ) -> np.ndarray:
        """The reasons of :meth:`check` (``[M]``, index into :data:`REASONS` or -1) without
        the distances: each pair the capsules cannot clear is a ``coal.collide`` with the
        clearance as its security margin (true exactly where the mesh distance is below it;
        an early-exit BVH traversal, ~20x cheaper than the distance), stopping at a
        configuration's first failure: the same valid / invalid verdict as :meth:`check`;
        where several checks fail, the reason is the first found (table, environment, self:
        cheapest first) rather than :meth:`check`'s first in order."""
        q = np.atleast_2d(np.asarray(q, float))
        if q.ndim != 2 or q.shape[1] != DOF:
            raise ValueError(f"q must be [M, {DOF}], got {q.shape}")
        tol = self.collision.cfg.clearance if clearance is None else float(clearance)
        obs = np.zeros((0, 7)) if obstacles is None else np.asarray(obstacles, float)
        env_lb, self_lb, floor_lb = self._lower_bounds(q, obs)
        lim = ~np.all((q >= self.collision.lower) & (q <= self.collision.upper), axis=-1)
        reason = np.where(lim, 0, -1)
        need = (env_lb < tol).any((1, 2)) | (self_lb < tol).any(1) | (floor_lb < tol).any(1)
        rows = np.nonzero(need & ~lim)[0]
        if not len(rows):
            return reason
        hit, mesh_hit = self._hit_tests(tol)
        obs_geoms = self._obstacles(obs)
        tfs = self._transforms(q[rows])
        for r, m in enumerate(rows):
            tf = tfs[r]
            # cheapest first: the table (vertex heights), then the pairs deepest first (a
            # deep capsule overlap is the likeliest mesh contact, and a hit ends the search)
            if any(self._table_hit(i, tf[i], tol, hit) for i in np.nonzero(floor_lb[m] < tol)[0]):
                reason[m] = 3
                continue
            env = np.nonzero(env_lb[m] < tol)
            for j in np.argsort(env_lb[m][env], kind="stable"):
                i, k = env[0][j], env[1][j]
                if mesh_hit(i, tf[i], *obs_geoms[k]):
                    reason[m] = 1
                    break
            if reason[m] >= 0:
                continue
            pairs = np.nonzero(self_lb[m] < tol)[0]
            for p in pairs[np.argsort(self_lb[m][pairs], kind="stable")]:
                a, b = self.self_pairs[p]
                if mesh_hit(a, tf[a], self.geoms[b], tf[b], b):
                    reason[m] = 2
                    break
        return reason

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

    def invalid_reason(self, q: np.ndarray, obstacles: np.ndarray | None = None) -> np.ndarray:
        """Like :meth:`CollisionModel.invalid_reason`, on the meshes: ``[M]`` index into
        :data:`REASONS` or -1."""
        return self.check(q, obstacles).reason

    def trajectory_reason(self, traj: np.ndarray, obstacles: np.ndarray | None = None) -> int:
        """First failure (index into :data:`REASONS`) over the densely interpolated
        ``traj [T, 6]``, on the meshes; -1 when valid."""
        dense = self.collision.densify(np.asarray(traj, float)[None])[0]
        r = self.check(dense, obstacles).reason
        bad = np.nonzero(r >= 0)[0]
        return int(r[bad[0]]) if len(bad) else -1


def describe(verdict: MeshVerdict, m: int = 0) -> str:
    """Human-readable reason of configuration ``m`` of a verdict."""
    r = int(verdict.reason[m])
    if r < 0:
        return "valid"
    if r == 0:
        return "joint limits"
    return f"{REASONS[r]}: {verdict.closest[m]} at {1e3 * verdict.distance[m]:.1f} mm"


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
