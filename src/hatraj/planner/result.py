"""The last stage of a planner call (a mixin of :class:`hatraj.planner.stages.Stages`):
the selected candidate made a :class:`PlanResult` with its clearance on the meshes, or the
failure said (the check and pair that fail the best candidate, the deadline, the time law's
rejections, the fallback's reason)."""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from hatraj.data.scene import Scene
from hatraj.planner.clock import Clock
from hatraj.planner.selection import Selection, path_clearance, selection_order
from hatraj.planner.state import PlanResult, _Call, _Job
from hatraj.robot.collision import REASONS

__all__ = ["ResultStage"]


class ResultStage:
    """The result stage of :class:`~hatraj.planner.planner.Planner` (it reads the
    planner's collision model and params, and :meth:`Stages._check`)."""

    def _result(self, job: _Job, call: _Call, clock: Clock, full_check: bool) -> PlanResult:
        """Selection: the chosen candidate, its clearance on the meshes, the failure."""
        scene = job.scene
        if job.q_goal is None:
            why = f"IK found no valid goal: {job.ik.detail}"
            r = self._failed(scene, call.sampler, job.warnings + [why])
            r.failure = why
            r.timing_ms = dict(job.timing)
            return r
        if job.selection is None:  # the deadline came before any candidate was sampled
            job.cands = np.zeros((0, self.diffusion.horizon, 6))
            job.selection = self._check(scene, job.cands, False)
        chk, cands = job.selection, job.cands
        best = chk.best_strict
        cut = bool(clock.cut) and best < 0
        t_full = 0.0
        before = None
        if full_check:  # every candidate, for pass rates (not part of the call's time)
            t = time.perf_counter()
            full = self._check(scene, cands, True)
            if job.time_rejected:  # strictly valid, but their motions were rejected
                strict = full.strict & ~(chk.checked & ~chk.strict)
                order = selection_order(full.manip, full.jerk)
                first = next((int(i) for i in order if strict[i]), -1)
                full = dataclasses.replace(full, strict=strict, best_strict=first)
            if not cut and (full.best_strict != best or full.best_paper != chk.best_paper):
                raise AssertionError("early-exit selection differs from the exhaustive one")
            chk = full
            if call.refine and not job.fallback_used:
                before = self._check(scene, job.unrefined, True) if job.refined else full
            t_full = time.perf_counter() - t
        sel = best if best >= 0 else chk.best_paper
        traj = cands[best] if best >= 0 else None
        rejected = cands[sel] if best < 0 and sel >= 0 else None
        failure = ""
        warnings = list(job.warnings)
        clearance = float("nan")
        with clock.stage("checks", [job.timing]):
            if traj is not None:  # reported with the plan: part of the call's checks
                dense = self.collision.densify(traj[None])[0]
                clearance = path_clearance(self.collision, dense, scene.capsules)
            else:
                failure = self._failure(scene, chk, rejected)
                if cut and chk.n == 0:
                    failure = (
                        f"deadline of {call.deadline_ms:.0f} ms reached in stage {clock.cut} "
                        "before any candidate was sampled"
                    )
                elif cut:
                    failure = (
                        f"deadline of {call.deadline_ms:.0f} ms reached in stage {clock.cut} "
                        f"with no strictly valid candidate yet; {failure}"
                    )
                if job.time_rejected:
                    failure += (
                        f"; {len(job.time_rejected)} strictly valid candidate(s) rejected by "
                        f"the time law ({job.time_rejected[0]})"
                    )
                if job.fallback_failure:
                    failure += f"; fallback: {job.fallback_failure}"
        if cut:
            warnings.append(f"deadline of {call.deadline_ms:.0f} ms reached in {clock.cut}")
        if job.time_rejected and traj is not None:
            warnings.append(
                f"{len(job.time_rejected)} strictly valid candidate(s) before this one were "
                f"rejected by the time law ({job.time_rejected[0]})"
            )
        timing = dict(job.timing)
        timing["checks_full"] = 1e3 * t_full
        return PlanResult(
            scene_id=scene.scene_id,
            trajectory=traj,
            dt=self.dt,
            success=bool(chk.best_paper >= 0),
            success_strict=bool(best >= 0),
            position_error_m=float(chk.pos_err[sel]) if sel >= 0 else float("nan"),
            orientation_error_deg=math.degrees(float(chk.ang_err[sel]))
            if sel >= 0
            else float("nan"),
            min_clearance_m=clearance,
            manipulability=float(chk.manip[sel]) if sel >= 0 else float("nan"),
            n_valid_candidates=int(chk.strict.sum()),
            timing_ms=timing,
            fallback_used=job.fallback_used,
            sampler="rrtconnect" if job.fallback_used else call.sampler,
            q_goal=job.q_goal,
            selection=chk,
            selection_unrefined=before,
            warnings=warnings,
            rejected_trajectory=rejected,
            failure=failure,
            motion=job.motion if traj is not None else None,
            candidates=cands if full_check else None,
        )

    def _failed(self, scene: Scene, sampler: str, warnings: list[str]) -> PlanResult:
        nan = float("nan")
        return PlanResult(
            scene.scene_id,
            None,
            self.dt,
            False,
            False,
            nan,
            nan,
            nan,
            nan,
            0,
            {"total": 0.0},
            False,
            sampler,
            None,
            None,
            None,
            warnings,
        )

    def _failure(self, scene: Scene, chk: Selection, rejected: np.ndarray | None) -> str:
        """Why no candidate passes: the check that fails the best paper-criterion one (on
        the meshes, with the pair), or the closest miss of the goal."""
        if rejected is None:
            k = int(np.argmin(chk.pos_err)) if chk.n else -1
            miss = (
                f" (closest {1e2 * chk.pos_err[k]:.1f} cm / "
                f"{math.degrees(float(chk.ang_err[k])):.1f} deg)"
                if k >= 0
                else ""
            )
            return (
                f"no candidate ends within {1e2 * self.eval_cfg.position_tol:.0f} cm / "
                f"{self.eval_cfg.orientation_tol_deg:.0f} deg of the goal{miss}"
            )
        r = int(self.collision.trajectories_verdict(rejected[None], scene.capsules)[0])
        what = REASONS[r] if r >= 0 else "the start or limits"
        dense = self.collision.densify(rejected[None])[0]
        v = self.collision.exact.check(dense, scene.capsules)
        bad = np.nonzero(v.reason >= 0)[0]
        where = ""
        if len(bad):
            m = int(bad[0])
            pair = v.closest[m].partition("|")[2]  # name the check of the pair it names
            if pair:
                what = "floor" if pair == "table" else REASONS[1 if pair[:4] == "obst" else 2]
            where = (
                f": {v.closest[m]} at {1e3 * v.distance[m]:.1f} mm, "
                f"{100.0 * m / max(len(dense) - 1, 1):.0f} % along the path"
            )
        return (
            f"no candidate passes the strict check (of {chk.n}); the best by the paper "
            f"criterion fails on {what}{where}"
        )
