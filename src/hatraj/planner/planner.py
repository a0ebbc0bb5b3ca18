"""The planner users call: load a trained checkpoint, plan on their own scenes.

>>> planner = Planner.load("models/consistency-jerk.ckpt")          # doctest: +SKIP
>>> result = planner.plan(scene, n_candidates=150)                  # doctest: +SKIP
>>> result.trajectory.shape                                         # (T, 6) rad

A consistency checkpoint holds its teacher too, so ``sampler="diffusion"`` (200 guided DDPM
steps with the teacher) works from the same file; a diffusion checkpoint supports only
``sampler="diffusion"``. Inference settings (guidance, tolerances) come from the
``guidance``, ``consistency_guidance`` and ``evaluate`` sections of a params file.
"""

from __future__ import annotations

import dataclasses
import math
import time
import zlib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hatraj.core.config import (
    CollisionConfig,
    Params,
    RobotConfig,
    check_params,
    from_params,
    load_params,
)
from hatraj.data.scene import Scene, SceneError
from hatraj.execution import Motion, timed_motion
from hatraj.learning.condition import Condition
from hatraj.learning.consistency import ConsistencyModel
from hatraj.learning.ddpm import DiffusionModel, safe_load_checkpoint, stored_section
from hatraj.planner.baselines import baseline_planner
from hatraj.planner.refinement import refine_trajectories
from hatraj.planner.selection import Selection, check_and_select, path_clearance
from hatraj.robot.collision import REASONS, CollisionModel
from hatraj.robot.factory import make_collision_model
from hatraj.robot.ik import IKResult, solve_ik
from hatraj.sampling import constraint_cost, sample, smoothing_projection

__all__ = ["PlanResult", "Planner", "resolve_device"]


@dataclasses.dataclass
class PlanResult:
    """The best trajectory of one scene and how it was found."""

    scene_id: str
    trajectory: np.ndarray | None  # [T, 6] rad; only when strictly valid (None: failed)
    dt: float  # s between waypoints
    success: bool  # paper criterion (5 cm / 10 deg)
    success_strict: bool  # + start, limits, dense collision check
    position_error_m: float
    orientation_error_deg: float
    min_clearance_m: float
    manipulability: float
    n_valid_candidates: int  # strict passes
    timing_ms: dict[str, float]  # sampling, guidance, checks, selection, fallback, total
    fallback_used: bool
    sampler: str
    q_goal: np.ndarray | None = None  # [6] the IK goal configuration the plan aimed at
    selection: Selection | None = None  # candidate checks (all candidates when full_check)
    selection_unrefined: Selection | None = None  # the same before refinement (full_check)
    warnings: list[str] = dataclasses.field(default_factory=list)
    # a failed plan: the best paper-criterion candidate (never to be executed) and why not
    rejected_trajectory: np.ndarray | None = None  # [T, 6] rad
    failure: str = ""  # "" when success_strict; else the check that fails, for a user
    motion: Motion | None = None  # the trajectory timed within the limits (execution.*)

    def to_json(self) -> dict[str, Any]:
        """The CLI's output line."""
        return {
            "scene_id": self.scene_id,
            "success": self.success,
            "success_strict": self.success_strict,
            "trajectory": None if self.trajectory is None else self.trajectory.tolist(),
            "failure": self.failure or None,
            "rejected_trajectory": None
            if self.rejected_trajectory is None
            else self.rejected_trajectory.tolist(),
            "dt": self.dt,
            "motion": None if self.motion is None else self.motion.to_json(),
            "position_error_m": _num(self.position_error_m),
            "orientation_error_deg": _num(self.orientation_error_deg),
            "min_clearance_m": _num(self.min_clearance_m),
            "manipulability": _num(self.manipulability),
            "n_valid_candidates": self.n_valid_candidates,
            "inference_ms": self.timing_ms.get("total", 0.0),
            "timing_ms": self.timing_ms,
            "fallback_used": self.fallback_used,
            "sampler": self.sampler,
            "warnings": list(self.warnings),
        }


def _num(v: float) -> float | None:
    return None if v != v else float(v)


def resolve_device(device: str, where: str = "device") -> torch.device:
    """``auto`` (CUDA when available, else CPU), ``cpu``, ``cuda`` or ``cuda:N``; a CUDA
    request without CUDA is a ``ValueError`` naming ``where``."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"{where} = {device!r} requested but no CUDA device is available")
    return torch.device(device)


class Planner:
    """A trained diffusion or consistency planner with the project's collision model.

    One call: validate the start (the real meshes), solve the max-manipulability valid IK
    goal (DLS, :func:`hatraj.robot.ik.solve_ik`), sample ``n`` guided candidates per scene
    conditioned on it, refine the lowest-cost ones (``refine:``), check them strictly and
    pick the max-manipulability valid one (:mod:`hatraj.planner.selection`)."""

    def __init__(
        self,
        consistency: ConsistencyModel | None,
        diffusion: DiffusionModel,
        collision: CollisionModel,
        params: Params,
    ) -> None:
        if not isinstance(params, Params):
            raise TypeError("Planner takes typed Params (check_params of params.yaml)")
        self.consistency = consistency
        self.diffusion = diffusion
        self.collision = collision
        self.params = params
        self.eval_cfg = params.evaluate
        self.guidance = params.guidance
        self.cm_guidance = params.consistency_guidance
        self.refine_cfg = params.refine
        self.smooth_cfg = params.smoothing
        self.ik_cfg = params.ik
        self.gen_cfg = params.generate
        self.dt = params.jerk.dt
        self.exec_cfg = params.execution
        self._fallback = None

    @property
    def device(self) -> torch.device:
        return self.diffusion.device

    @classmethod
    def load(
        cls,
        checkpoint: str | Path,
        device: str = "auto",
        params: str | Path | Mapping[str, Any] | Params = "params.yaml",
    ) -> Planner:
        """Load a ``.ckpt`` (consistency or diffusion) or an MLflow URI (``runs:/...``,
        ``models:/...``) whose artifacts hold one; ``params``: a params file, its loaded
        mapping or typed :class:`Params` (every section checked; ``robot`` and
        ``collision`` are the checkpoint's own)."""
        checkpoint = str(checkpoint)
        if "://" in checkpoint or checkpoint.startswith(("runs:/", "models:/")):
            import mlflow

            local = mlflow.artifacts.download_artifacts(checkpoint)
            cands = sorted(Path(local).rglob("*.ckpt")) if Path(local).is_dir() else [local]
            if not cands:
                raise FileNotFoundError(f"{checkpoint}: no .ckpt file among its artifacts")
            checkpoint = str(cands[0])
        path = Path(checkpoint)
        if not path.is_file():
            raise FileNotFoundError(
                f"{path}: checkpoint not found (train with `dvc repro`, or pass --checkpoint)"
            )
        if isinstance(params, Params):
            p = params
        else:
            p = check_params(params if isinstance(params, Mapping) else load_params(params))
        dev = resolve_device(device)
        hp = safe_load_checkpoint(path)["hyper_parameters"]
        # the robot and collision geometry the model was trained with
        p = dataclasses.replace(
            p,
            robot=from_params(RobotConfig, hp["robot"], "robot"),
            collision=from_params(CollisionConfig, stored_section(hp, "collision"), "collision"),
        )
        collision = make_collision_model(p.robot, p.collision)
        if "distill" in hp:
            cm = ConsistencyModel.from_checkpoint(path).to(dev)
            teacher = DiffusionModel(cm.teacher, cm.normalizer, cm.chain, dict(hp))
            return cls(cm, teacher.to(dev), collision, p)
        if "train" in hp:
            return cls(None, DiffusionModel.from_checkpoint(path).to(dev), collision, p)
        raise ValueError(f"{path}: not a hatraj diffusion or consistency checkpoint")

    # ---- planning ------------------------------------------------------------------------
    def check_scene(self, scene: Scene) -> list[str]:
        """Validate q_start on the real meshes: raise :class:`SceneError` (naming the pair
        in contact) if it is out of the joint limits or in collision; return warnings if it
        is collision-free but inside the clearance margin (the plan must leave it)."""
        q = np.asarray(scene.q_start, float)[None]
        if self.collision.cfg.exact_check:
            v = self.collision.exact.check(q, scene.capsules)
            r, d, pair = int(v.reason[0]), float(v.distance[0]), v.closest[0]
        else:
            r = int(self.collision.invalid_reason(q, scene.capsules)[0])
            d, pair = (-1.0 if r > 0 else 1.0), REASONS[max(r, 0)]
        if r == 0:
            raise SceneError(
                f"scene '{scene.scene_id}': 'q_start' is outside the joint limits [-pi, pi]"
            )
        if r > 0 and d <= 0.0:
            raise SceneError(
                f"scene '{scene.scene_id}': 'q_start' is in collision ({REASONS[r]}: {pair}, "
                f"{1e3 * d:.1f} mm); move the start out of collision"
            )
        if r > 0:
            return [
                f"scene '{scene.scene_id}': q_start is {1e3 * d:.1f} mm from collision "
                f"({pair}), inside the {1e3 * self.collision.cfg.clearance:.0f} mm clearance; "
                "the plan must leave the margin"
            ]
        return []

    def plan(self, scene: Scene, **kwargs: Any) -> PlanResult:
        """One scene; keyword arguments as :meth:`plan_batch`."""
        return self.plan_batch([scene], **kwargs)[0]

    def _timesteps(self, steps: Sequence[int] | int | None) -> tuple[int, ...] | None:
        if steps is None:
            return None
        K = self.diffusion.sched.steps
        if isinstance(steps, int):
            if steps < 1:
                raise ValueError(f"steps must be >= 1, got {steps}")
            return tuple(int(np.rint(v)) for v in np.linspace(K - 1, 0, steps))
        return tuple(int(s) for s in steps)

    def solve_goal(self, scene: Scene, seed: int) -> np.ndarray | None:
        """The max-manipulability valid IK configuration ``[6]`` of the scene's goal pose
        (None if IK finds none; :meth:`solve_goal_result` says why)."""
        ik = self.solve_goal_result(scene, seed)
        return ik.q if ik.success else None

    def solve_goal_result(self, scene: Scene, seed: int) -> IKResult:
        """:func:`hatraj.robot.ik.solve_ik` of the scene's goal pose, seeded by ``seed`` and
        the scene id."""
        rng = np.random.default_rng([seed, zlib.crc32(scene.scene_id.encode())])
        return solve_ik(
            self.collision,
            scene.goal_position,
            scene.goal_rotation,
            self.ik_cfg,
            rng,
            scene.capsules,
        )

    def plan_batch(
        self,
        scenes: Sequence[Scene],
        *,
        n_candidates: int | None = None,
        sampler: str = "consistency",
        steps: Sequence[int] | int | None = None,
        seed: int | None = None,
        fallback: str | None = None,
        refine: bool | None = None,
        full_check: bool = False,
        rate_hz: float | None = None,
        timed: bool = True,
    ) -> list[PlanResult]:
        """Plan several scenes with one batched sampler call (``S * n`` candidates).

        ``n_candidates`` defaults to ``evaluate.n_candidates``; ``steps``: the consistency
        timesteps, or an int M for M evenly spaced ones (ignored by diffusion);
        ``refine`` overrides ``refine.enabled``; ``fallback="rrtconnect"`` plans with OMPL
        when no candidate passes; ``full_check`` checks every candidate (pass rates, and
        the unrefined candidates too) instead of stopping at the selected one; ``timed``:
        time the selected trajectory (:func:`hatraj.execution.timed_motion`, sampled at
        ``rate_hz``, default ``execution.rate_hz``) into ``PlanResult.motion``."""
        if sampler not in ("consistency", "diffusion"):
            raise ValueError(f"sampler must be 'consistency' or 'diffusion', got {sampler!r}")
        if sampler == "consistency" and self.consistency is None:
            raise ValueError("this is a diffusion checkpoint: use sampler='diffusion'")
        if fallback not in (None, "rrtconnect"):
            raise ValueError(f"fallback must be None or 'rrtconnect', got {fallback!r}")
        n = self.eval_cfg.n_candidates if n_candidates is None else int(n_candidates)
        if n < 1:
            raise ValueError(f"n_candidates must be >= 1, got {n}")
        if not scenes:
            return []
        do_refine = self.refine_cfg.enabled if refine is None else bool(refine)
        seed = int(seed) if seed is not None else self.eval_cfg.seed
        dev = self.device
        t0 = time.perf_counter()
        warnings = [self.check_scene(s) for s in scenes]
        iks = [self.solve_goal_result(s, seed) for s in scenes]
        goals = [ik.q for ik in iks]
        t_ik = time.perf_counter() - t0
        live = [i for i, g in enumerate(goals) if g is not None]
        out: list[PlanResult | None] = [None] * len(scenes)
        for i in set(range(len(scenes))) - set(live):
            why = f"IK found no valid goal: {iks[i].detail}"
            out[i] = self._failed(scenes[i], sampler, warnings[i] + [why])
            out[i].failure = why
        if live:
            sub = [scenes[i] for i in live]
            cond = Condition.from_scenes(sub, np.stack([goals[i] for i in live])).to(dev)
            rep = cond.repeat(n)
            cost = constraint_cost(self.collision, rep)
            gen = torch.Generator(device=dev).manual_seed(seed)
            stats: dict[str, float] = {}
            in_loop = self.smooth_cfg.modes if self.smooth_cfg.in_sampler else 0
            t1 = time.perf_counter()
            opts = {"cost": cost, "generator": gen, "stats": stats, "smooth_modes": in_loop}
            opts["precision"] = self.eval_cfg.precision
            if sampler == "consistency":
                steps_ = self._timesteps(steps)
                res = sample(
                    self.consistency, cond, n, guidance=self.cm_guidance, timesteps=steps_, **opts
                )
            else:
                res = sample(self.diffusion, cond, n, guidance=self.guidance, **opts)
            q = res.trajectories.reshape(len(sub) * n, *res.trajectories.shape[2:])
            q = smoothing_projection(q, self.smooth_cfg.modes)
            t_sample = time.perf_counter() - t1
            raw = q.double().cpu().numpy().reshape(len(sub), n, *q.shape[1:])
            for j, i in enumerate(live):
                self._fix_ends(raw[j], scenes[i], goals[i])
            # refinement only where no sampled candidate passes (the learned prior first)
            t2 = time.perf_counter()
            first = [self._check(scenes[i], raw[j], False) for j, i in enumerate(live)]
            t_check = time.perf_counter() - t2
            need = [j for j, c in enumerate(first) if c.best_strict < 0] if do_refine else []
            refined: dict[int, np.ndarray] = {}
            t_refine = 0.0
            if need:
                t3 = time.perf_counter()
                rows = torch.cat([torch.arange(j * n, (j + 1) * n) for j in need]).to(dev)
                better = self._refine(q[rows], cost.subset(rows), len(need), n)
                for k, j in enumerate(need):
                    refined[j] = self._fix_ends(better[k], scenes[live[j]], goals[live[j]])
                t_refine = time.perf_counter() - t3
            for j, i in enumerate(live):
                timing = {
                    "ik": 1e3 * t_ik / len(scenes),
                    "sampling": 1e3 * t_sample / len(sub),
                    "guidance": 1e3 * stats.get("guidance_s", 0.0) / len(sub),
                    "refinement": 1e3 * t_refine / len(sub),
                    "first_checks": 1e3 * t_check / len(sub),
                }
                r = self._select(
                    scenes[i],
                    goals[i],
                    refined.get(j, raw[j]),
                    timing,
                    fallback,
                    sampler,
                    full_check,
                    raw[j] if (full_check and do_refine) else None,
                    None if j in refined else first[j],
                )
                r.warnings = warnings[i] + r.warnings
                if timed and r.trajectory is not None:
                    self._time(r, scenes[i], rate_hz)
                out[i] = r
        return [r for r in out if r is not None]

    def _time(self, r: PlanResult, scene: Scene, rate_hz: float | None) -> None:
        """``r.motion``: the selected trajectory timed within ``execution``'s limits
        (:func:`hatraj.execution.timed_motion`: with the speed-and-separation bound, the
        executed positions checked again); when no timing passes, the plan fails."""
        t0 = time.perf_counter()
        motion, why = timed_motion(
            self.collision, r.trajectory, scene.capsules, self.exec_cfg, rate_hz
        )
        r.timing_ms["time_law"] = 1e3 * (time.perf_counter() - t0)
        r.timing_ms["total"] += r.timing_ms["time_law"]
        if motion is None:
            r.rejected_trajectory, r.trajectory = r.trajectory, None
            r.success_strict = False
            r.failure = f"time law: {why}"
            return
        r.motion = motion

    def _refine(self, q: torch.Tensor, cost, S: int, n: int) -> np.ndarray:
        """Refine the ``refine.candidates`` lowest-cost candidates of each scene
        (``q [S * n, T, 6]``); returns all candidates ``[S, n, T, 6]`` (float64)."""
        cfg = self.refine_cfg
        with torch.no_grad():
            c = cost(q).reshape(S, n)
        k = n if cfg.candidates < 0 else min(cfg.candidates, n)
        pick = torch.argsort(c, dim=1)[:, :k]  # [S, k]
        flat = (pick + torch.arange(S, device=q.device)[:, None] * n).reshape(-1)
        sub_cost = cost.subset(flat)
        fixed_goal = bool(self.diffusion.inpaint_goal)
        better = refine_trajectories(q[flat], sub_cost, cfg, fixed_goal=fixed_goal)
        out = q.detach().clone()
        out[flat] = better.to(out.dtype)
        return out.double().cpu().numpy().reshape(S, n, *q.shape[1:])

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

    def _select(
        self,
        scene: Scene,
        q_goal: np.ndarray,
        cands: np.ndarray,
        timing: dict[str, float],
        fallback: str | None,
        sampler: str,
        full_check: bool,
        unrefined: np.ndarray | None,
        checked: Selection | None = None,
    ) -> PlanResult:
        t0 = time.perf_counter()
        # what a user call costs: early exit (already done when the candidates are unrefined)
        chk = checked if checked is not None else self._check(scene, cands, False)
        t1 = time.perf_counter()
        if full_check:  # every candidate, for pass rates (not part of the call's time)
            full = self._check(scene, cands, True)
            if full.best_strict != chk.best_strict or full.best_paper != chk.best_paper:
                raise AssertionError("early-exit selection differs from the exhaustive one")
            chk = full
        best = chk.best_strict
        used = False
        t_fb = 0.0
        t_full = time.perf_counter() - t1
        if best < 0 and fallback == "rrtconnect":
            t2 = time.perf_counter()
            if self._fallback is None:
                from hatraj.data.ompl_planning import seed_ompl

                seed_ompl(self.eval_cfg.seed)
                self._fallback = baseline_planner(
                    "rrtconnect",
                    self.collision,
                    self.ik_cfg,
                    self.gen_cfg,
                    self.eval_cfg.rrtconnect_iterations,
                    self.eval_cfg.seed,
                )
            fb = self._fallback(scene)
            t_fb = time.perf_counter() - t2
            if len(fb):
                fchk = self._check(scene, fb, full_check)
                if fchk.best_strict >= 0:
                    cands, chk, best, used = fb, fchk, fchk.best_strict, True
        sel = best if best >= 0 else chk.best_paper
        traj = cands[best] if best >= 0 else None
        rejected = cands[sel] if best < 0 and sel >= 0 else None
        failure = "" if best >= 0 else self._failure(scene, chk, rejected)
        clearance = float("nan")
        t3 = time.perf_counter()
        if traj is not None:  # reported with the plan: part of the call's checks
            dense = self.collision.densify(traj[None])[0]
            clearance = path_clearance(self.collision, dense, scene.capsules)
        t_clear = time.perf_counter() - t3
        timing = dict(timing)
        timing["checks"] = 1e3 * (t1 - t0 + t_clear) + timing.pop("first_checks", 0.0)
        timing["checks_full"] = 1e3 * t_full
        timing["fallback"] = 1e3 * t_fb
        timing["total"] = (
            sum(timing[k] for k in ("ik", "sampling", "refinement", "checks"))
            + (timing["fallback"])
        )
        before = None
        if unrefined is not None:
            before = chk if checked is not None else self._check(scene, unrefined, True)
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
            fallback_used=used,
            sampler="rrtconnect" if used else sampler,
            q_goal=q_goal,
            selection=chk,
            selection_unrefined=before,
            rejected_trajectory=rejected,
            failure=failure,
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
            where = (
                f": {v.closest[m]} at {1e3 * v.distance[m]:.1f} mm, "
                f"{100.0 * m / max(len(dense) - 1, 1):.0f} % along the path"
            )
        return (
            f"no candidate passes the strict check (of {chk.n}); the best by the paper "
            f"criterion fails on {what}{where}"
        )

    def _fix_ends(self, cands: np.ndarray, scene: Scene, q_goal: np.ndarray) -> np.ndarray:
        """Bit-exact start (and inpainted goal) on candidates ``[n, T, 6]``, in place (the
        samplers work in float32)."""
        cands[:, 0] = scene.q_start
        if self.diffusion.inpaint_goal:
            cands[:, -1] = q_goal
        return cands

    def _check(self, scene: Scene, cands: np.ndarray, full: bool) -> Selection:
        return check_and_select(
            self.collision,
            scene.q_start,
            scene.goal_position,
            scene.goal_rotation,
            scene.capsules,
            cands,
            self.eval_cfg,
            self.dt,
            full=full,
        )
