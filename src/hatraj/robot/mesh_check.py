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

import numpy as np

from hatraj.robot.capsules import REASONS, Distances
from hatraj.robot.mesh_geometry import _BIG, MeshGeometry, _Frames
from hatraj.robot.ur5 import DOF

__all__ = ["MeshChecker", "MeshVerdict"]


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


class MeshChecker(MeshGeometry):
    """Exact mesh distances and validity for one capsule model's robot."""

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
