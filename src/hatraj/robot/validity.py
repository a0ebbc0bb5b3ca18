"""The one validity verdict of the project, as a mixin of
:class:`hatraj.robot.collision.CollisionModel`: joints within the URDF's limits, and at least
``collision.clearance`` metres to every obstacle capsule, between every non-adjacent robot
link pair, and above the table top, decided on the UR5's meshes.

The fitted capsules enclose the meshes, so a configuration they clear is valid (fast, the
compiled :class:`~hatraj.robot.fast_check.FastCheck`); every capsule failure is re-decided
on the meshes (:class:`~hatraj.robot.mesh_check.MeshChecker`). IK, OMPL's state and motion
validators, start sampling, the candidates' strict check, the time law's executed check,
replanning and ``generate`` all ask :meth:`Verdicts.invalid_reason` /
:meth:`Verdicts.trajectories_verdict`.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from hatraj.robot.capsules import interpolate_segment
from hatraj.robot.fast_check import FastCheck
from hatraj.robot.mesh_check import MeshChecker
from hatraj.robot.ur5 import DOF

__all__ = ["Verdicts"]

_PATH_CHUNK = 8  # near misses along a path re-decided on the meshes this many at a time
_PATH_FIRST = 2  # of a path's margin run, this many first (most paths that close in, at once)
_VERDICT_CHUNK = 48  # configurations of a dense path checked on the meshes at a time
_MESH_BIG = 1e3  # the mesh checker's distance of a configuration with no pair measured
_CLOSEST_CHUNK = 8  # configurations measured at a time, closest first (validity only)
_SUBSAMPLE = 8  # every this many configurations of a dense path looked at first (validity)


class Verdicts:
    """Validity of configurations, segments and paths for a capsule model (mixed into
    :class:`~hatraj.robot.collision.CollisionModel`: it reads the model's ``cfg``,
    ``chain`` limits, ``distances`` and ``clearance``)."""

    # ---- validity (numpy, compiled) ------------------------------------------------------
    @functools.cached_property
    def fast(self):
        """The compiled verdicts (:class:`hatraj.robot.fast_check.FastCheck`) of this model."""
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
        if trajs.shape[1] < 2 or trajs.shape[0] == 0:  # one configuration: nothing between
            return trajs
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
                capsule_reason[0] > 0 and self._start_verdict(dense[0], obs) < 0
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
        # has the path left the clearance margin yet? A start the meshes clear has no margin
        # run (it ends before its first configuration): asked as the cheap verdict, once
        # per start and obstacle set, not measured as the run's distances
        left = bool(capsule_reason[0] > 0) and self._start_verdict(dense[0], obs) < 0
        first_reason = -1  # reason of configuration 0 while the path has not left it
        prev = -math.inf  # mesh distance of the margin run's last configuration so far
        for c in range(0, len(dense), _VERDICT_CHUNK):
            chunk = dense[c : c + _VERDICT_CHUNK]
            cr = capsule_reason[c : c + _VERDICT_CHUNK]
            reason = np.where(cr == 0, 0, -1)
            if left:  # only the verdicts matter now (the start's is known)
                skip = 1 if c == 0 else 0
                bad = self._first_mesh_failure(chunk[skip:], cr[skip:], obs, ordered=c == 0)
                if bad >= 0:
                    return bad
                continue
            # the leading margin run: measured on the meshes (distances) a few at a time
            # until its first clear configuration; after it only the verdicts matter
            # (the first few first: a path that closes in usually does so at once)
            end = int(np.argmax(cr < 0)) if (cr < 0).any() else len(cr)
            distance = np.full(len(cr), _MESH_BIG)
            i, size = 0, _PATH_FIRST
            while i < end:
                j = min(i + size, end)
                rows = i + np.nonzero(cr[i:j] > 0)[0]
                if len(rows):
                    v = self.exact.margin_check(chunk[rows], obs)
                    reason[rows], distance[rows] = v.reason, v.distance
                clear = np.nonzero(reason[i:j] < 0)[0]
                stop = i + int(clear[0]) if len(clear) else j
                if c == 0 and i == 0 and stop > 0:
                    first_reason = int(reason[0])
                # the margin run: collision-free, not a joint-limit failure, not closing in
                run = distance[i:stop]
                before = np.concatenate([[prev], run[:-1]])
                ok = (reason[i:stop] > 0) & (run > 0.0) & (run >= before - slack)
                lead_bad = np.nonzero(~ok)[0]
                if len(lead_bad):
                    return int(reason[i + lead_bad[0]])
                if stop > i:
                    prev = float(run[-1])
                if len(clear):
                    end = stop
                    break
                i, size = j, _PATH_CHUNK
            if end == len(cr):
                continue
            left = True
            bad = self._first_mesh_failure(chunk[end + 1 :], cr[end + 1 :], obs, ordered=True)
            if bad >= 0:
                return bad
        return -1 if left else first_reason

    def _start_verdict(self, q: np.ndarray, obs: np.ndarray | None) -> int:
        """The mesh verdict of one configuration ``q [6]`` among ``obs [N, 7]`` (a path's
        start), remembered for the last start and obstacle set asked: every candidate of a
        call starts there."""
        key = (q.tobytes(), None if obs is None else obs.tobytes(), self.cfg.clearance)
        memo = getattr(self, "_start_memo", None)
        if memo is None or memo[0] != key:
            memo = (key, int(self.exact.verdict(q[None], obs)[0]))
            self._start_memo = memo
        return memo[1]

    def _first_mesh_failure(
        self,
        dense: np.ndarray,
        capsule_reason: np.ndarray,
        obs: np.ndarray | None,
        ordered: bool,
    ) -> int:
        """The reason (index into :data:`REASONS`) of the first of ``dense [M, 6]`` that fails
        on the meshes, -1 if none: the capsule failures ``capsule_reason [M] > 0`` decided by
        the cheap mesh verdict (collide); ``ordered``: the first failing one's reason then
        measured as :meth:`MeshChecker.check` orders it (environment, self, table), else the
        verdict's (the first found)."""
        reason = np.where(capsule_reason == 0, 0, -1)
        rows = np.nonzero(capsule_reason > 0)[0]
        if len(rows):
            reason[rows] = self.exact.verdict(dense[rows], obs)
        idx = np.nonzero(reason >= 0)[0]
        if not len(idx):
            return -1
        i = int(idx[0])
        if reason[i] == 0 or not ordered:
            return int(reason[i])
        return int(self.exact.check(dense[i : i + 1], obs).reason[0])

    # ---- differentiable constraint cost (torch or numpy) -----------------------------
