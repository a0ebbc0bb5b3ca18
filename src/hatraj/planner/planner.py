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
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hatraj.core.config import (
    CollisionConfig,
    ConfigError,
    Params,
    PlannerConfig,
    RobotConfig,
    from_params,
)
from hatraj.core.sources import resolve_params
from hatraj.data.scene import Scene, SceneError
from hatraj.execution import Motion, timed_motion
from hatraj.learning.condition import Condition
from hatraj.learning.consistency import ConsistencyModel
from hatraj.learning.ddpm import (
    DiffusionModel,
    safe_load_checkpoint,
    stored_params,
    stored_section,
)
from hatraj.planner.clock import Clock
from hatraj.planner.refinement import refine_trajectories
from hatraj.planner.selection import (
    Selection,
    check_and_select,
    path_clearance,
    selection_order,
)
from hatraj.robot.collision import REASONS, CollisionModel
from hatraj.robot.escape import margin_escape
from hatraj.robot.factory import make_collision_model
from hatraj.robot.ik import IKResult, solve_ik
from hatraj.robot.kinematics import forward_kinematics
from hatraj.sampling import constraint_cost, sample, smoothing_projection

__all__ = ["PlanResult", "Planner", "WarmStart", "resolve_device"]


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
    candidates: np.ndarray | None = None  # [n, T, 6] rad, every candidate (full_check only)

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


@dataclasses.dataclass(frozen=True)
class WarmStart:
    """A warm start for one scene of :meth:`Planner.plan_batch` (a replan): ``prior
    [T, 6]`` (rad) a trajectory to try first (its ends set to the scene's start and goal),
    then ``sdedit`` candidates made from it by the consistency model at ``timestep`` (noised
    there, one step; SDEdit); ``q_goal_near [6]``: of the IK goal's valid solutions take
    the closest to it (keeps a moving goal on one IK branch) instead of the most
    manipulable."""

    prior: np.ndarray | None = None
    sdedit: int = 0
    timestep: int = 0
    q_goal_near: np.ndarray | None = None


_CALL_STAGES = ("ik", "warm_start", "sampling", "checks", "refinement", "fallback", "time_law")
_EXHAUSTIVE_ORDER = ("refine", "fallback")  # anytime=False: every candidate in one round


@dataclasses.dataclass(frozen=True)
class _Call:
    """The validated options of one :meth:`Planner.plan_batch` call."""

    n: int
    rounds: tuple[int, ...]  # candidates sampled per round (the anytime search: first, rest)
    sampler: str
    steps: tuple[int, ...] | None
    seed: int
    fallback: str
    refine: bool
    deadline_ms: float
    anytime: bool
    order: tuple[str, ...]  # the steps after the first batch (planner.order)
    cfg: PlannerConfig  # the anytime settings of the call (planner:, or a replan's)
    timed: bool = True  # a selection counts only once the time law accepts its motion
    rate_hz: float | None = None  # the motion's sample rate (None: execution.rate_hz)


@dataclasses.dataclass
class _Job:
    """One scene's state through the stages of a call."""

    scene: Scene
    sampler: str
    warnings: list[str] = dataclasses.field(default_factory=list)
    ik: IKResult | None = None
    q_goal: np.ndarray | None = None  # [6] rad
    q: torch.Tensor | None = None  # [m, T, 6] the sampler's candidates (float32, device)
    cands: np.ndarray | None = None  # [m, T, 6] the same, float64, exact ends
    invalid: np.ndarray | None = None  # [m] found strictly invalid already
    selection: Selection | None = None
    unrefined: np.ndarray | None = None  # [m, T, 6] the candidates before refinement
    refined: bool = False
    fallback_used: bool = False
    fallback_failure: str = ""
    motion: Motion | None = None  # the selected candidate timed (timed calls)
    time_rejected: list[str] = dataclasses.field(default_factory=list)  # why, per rejection
    timing: dict[str, float] = dataclasses.field(
        default_factory=lambda: dict.fromkeys((*_CALL_STAGES, "guidance", "checks_full"), 0.0)
    )

    @property
    def found(self) -> bool:
        return self.selection is not None and self.selection.best_strict >= 0

    def add(self, q: torch.Tensor, cands: np.ndarray) -> None:
        """Append a round of candidates (``q [k, T, 6]``, ``cands [k, T, 6]``)."""
        if self.q is None:
            self.q, self.cands = q, cands
            self.invalid = np.zeros(len(cands), bool)
            return
        self.q = torch.cat([self.q, q])
        self.cands = np.concatenate([self.cands, cands])
        self.invalid = np.concatenate([self.invalid, np.zeros(len(cands), bool)])

    def use_fallback(self, cands: np.ndarray, selection: Selection, motion: Motion | None) -> None:
        self.cands, self.selection, self.fallback_used = cands, selection, True
        self.invalid = selection.checked & ~selection.strict
        self.motion = motion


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
        self.consistency = consistency if consistency is None else consistency.eval()
        self.diffusion = diffusion.eval()  # inference only: no mode switch in each call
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
        self.planner_cfg = params.planner
        self._ompl_seeded = False
        if self.planner_cfg.threads > 0:
            torch.set_num_threads(self.planner_cfg.threads)

    @property
    def device(self) -> torch.device:
        return self.diffusion.device

    @classmethod
    def load(
        cls,
        checkpoint: str | Path,
        device: str = "auto",
        params: str | Path | Mapping[str, Any] | Params | None = None,
        overrides: Iterable[str] = (),
    ) -> Planner:
        """Load a ``.ckpt`` (consistency or diffusion) or an MLflow URI (``runs:/...``,
        ``models:/...``) whose artifacts hold one. Its params are the ones it was trained
        with (a checkpoint carries them); ``params``, a params file or loaded mapping, sets
        the keys it names over them, typed :class:`Params` replace them; ``overrides``
        (``section.key=value``) go last. ``robot`` and ``collision`` are always the
        checkpoint's own. An older checkpoint without stored params needs ``params``."""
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
        hp = safe_load_checkpoint(path)["hyper_parameters"]
        stored = stored_params(hp)
        if stored is None and params is None:
            raise ConfigError(
                f"{path}: this checkpoint carries no params (written before checkpoints "
                "stored them): pass the params file it was trained with (--params "
                "params.yaml), or retrain it (`dvc repro`)"
            )
        p = resolve_params(stored, params, overrides)
        dev = resolve_device(device)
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
            planner = cls(cm, teacher.to(dev), collision, p)
        elif "train" in hp:
            planner = cls(None, DiffusionModel.from_checkpoint(path).to(dev), collision, p)
        else:
            raise ValueError(f"{path}: not a hatraj diffusion or consistency checkpoint")
        planner.warm_up()
        return planner

    def warm_up(self) -> None:
        """One plan of a free-space scene (a goal beside an upright arm, a capsule far away),
        so that no user call pays for loading the compiled (numba) checks and IK, the first
        network call and the time law's imports (a few hundred ms, at load time instead)."""
        up = np.array([0.0, -math.pi / 2, 0.0, -math.pi / 2, 0.0, 0.0])
        fk = forward_kinematics(self.collision.chain, up + 0.3)
        far = np.array([[3.0, 3.0, 0.0, 3.0, 3.0, 0.5, 0.1]])
        scene = Scene("warm-up", up, fk.ee_pos, fk.ee_rot, far, ["far"])
        sampler = "consistency" if self.consistency is not None else "diffusion"
        self.plan(scene, n_candidates=2, sampler=sampler, deadline_ms=0.0, fallback="none")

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

    def replan(self, scene: Scene, t: float, commanded, previous=None, cfg=None):
        """One cycle of replanning for a moving ``scene`` at observation time ``t`` (s),
        from the ``commanded`` motion being executed (a
        :class:`hatraj.execution.junction.Commanded`), warm-started from ``previous`` (the
        last :class:`hatraj.planner.replan.Replan`); see :mod:`hatraj.planner.replan`."""
        from hatraj.planner.replan import replan

        return replan(self, scene, t, commanded, previous, cfg)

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

    def solve_goal_result(self, scene: Scene, seed: int, stop=None) -> IKResult:
        """:func:`hatraj.robot.ik.solve_ik` of the scene's goal pose, seeded by ``seed`` and
        the scene id (``stop``: a deadline test before its retry batch)."""
        rng = np.random.default_rng([seed, zlib.crc32(scene.scene_id.encode())])
        return solve_ik(
            self.collision,
            scene.goal_position,
            scene.goal_rotation,
            self.ik_cfg,
            rng,
            scene.capsules,
            stop=stop,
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
        deadline_ms: float | None = None,
        anytime: bool = True,
        warm: Sequence[WarmStart | None] | None = None,
        anytime_cfg: PlannerConfig | None = None,
    ) -> list[PlanResult]:
        """Plan several scenes; the sampler runs batched over the scenes of each round.

        The stages, each timed in ``PlanResult.timing_ms``: ``ik`` (the start on the meshes,
        the IK goal) -> ``sampling`` (``planner.first_candidates`` candidates per scene, then
        the rest of ``n_candidates`` only for scenes where none passes) -> ``checks`` (strict,
        in selection order, stopping at the first pass) -> ``refinement`` (the lowest-cost
        candidates, where still none passes) -> ``fallback`` (OMPL RRTConnect to the IK
        goal, smoothed by the same refinement) -> selection (clearance) -> ``time_law``.
        ``deadline_ms`` (default ``planner.deadline_ms``; 0 = none) is tested before every
        bounded step: the call returns its best strictly valid plan, or fails naming the
        deadline, within the deadline plus one step.

        ``sampler="rrtconnect"``: no learned stage, the fallback alone (the classical planner
        with the same checks, smoothing and time law). ``anytime=False`` is the paper's
        method as ``evaluate`` measures it: all
        ``n_candidates`` in one round, no deadline, no fallback unless ``fallback`` says so.
        ``n_candidates`` defaults to ``evaluate.n_candidates``; ``steps``: the consistency
        timesteps, or an int M for M evenly spaced ones (ignored by diffusion); ``refine``
        overrides ``refine.enabled``; ``fallback``: ``"none"`` or ``"rrtconnect"`` (default
        ``planner.fallback``, or none without ``anytime``); ``full_check`` checks every
        candidate too (pass rates, and the unrefined candidates); ``timed``: time the
        selected trajectory (:func:`hatraj.execution.timed_motion`, sampled at ``rate_hz``,
        default ``execution.rate_hz``) into ``PlanResult.motion``. ``warm``: a
        :class:`WarmStart` (or None) per scene, tried before the first batch (stage
        ``warm_start``); ``anytime_cfg``: the anytime settings instead of ``planner:``."""
        call = self._call(
            n_candidates, sampler, steps, seed, fallback, refine, deadline_ms, anytime,
            anytime_cfg,
        )  # fmt: skip
        call = dataclasses.replace(call, timed=bool(timed), rate_hz=rate_hz)
        if not scenes:
            return []
        if warm is not None and len(warm) != len(scenes):
            raise ValueError(f"warm: {len(warm)} entries for {len(scenes)} scenes")
        warm = list(warm) if warm is not None else [None] * len(scenes)
        clock = Clock(call.deadline_ms)
        jobs = [self._goal_stage(s, call, clock, w) for s, w in zip(scenes, warm)]
        live = [j for j in jobs if j.q_goal is not None]
        gen = torch.Generator(device=self.device).manual_seed(call.seed)
        for j, w in zip(jobs, warm):
            if w is not None and w.prior is not None and j.q_goal is not None:
                self._warm_stage(j, w, call, gen, clock)
        # the first batch, then the later steps in their order while nothing passes; the
        # steps before the fallback stop early enough to leave it its reserve
        first, *rest = call.rounds
        todo = [j for j in live if not j.found]
        if call.sampler != "rrtconnect" and todo and not clock.expired():
            self._sample_and_check(todo, first, call, gen, clock, 0.0)
        for k, step in enumerate(call.order):
            todo = [j for j in live if not j.found]
            later = call.order[k + 1 :]
            reserve = call.cfg.fallback_reserve_ms if "fallback" in later else 0.0
            if not todo or clock.expired(reserve):
                break
            if step == "more_candidates" and rest:
                self._sample_and_check(todo, rest[0], call, gen, clock, reserve)
            elif step == "refine":
                self._refine_stage(todo, call, clock, reserve)
            elif step == "fallback":
                for j in todo:
                    if not clock.expired():
                        self._fallback_stage(j, call, clock)
        out = [self._result(j, call, clock, full_check) for j in jobs]
        for r in out:
            r.timing_ms["total"] = sum(r.timing_ms.get(k, 0.0) for k in _CALL_STAGES)
        return out

    # ---- the stages ----------------------------------------------------------------------
    def _sample_and_check(
        self,
        jobs: list[_Job],
        size: int,
        call: _Call,
        gen: torch.Generator,
        clock: Clock,
        reserve_ms: float,
    ) -> None:
        if jobs:
            self._sample_stage(jobs, size, call, gen, clock)
            for j in jobs:
                self._check_stage(j, call, clock, reserve_ms)

    def _call(
        self, n, sampler, steps, seed, fallback, refine, deadline_ms, anytime, cfg=None
    ) -> _Call:
        """The validated options of one call."""
        pc = self.planner_cfg if cfg is None else cfg
        if sampler not in ("consistency", "diffusion", "rrtconnect"):
            raise ValueError(
                f"sampler must be 'consistency', 'diffusion' or 'rrtconnect', got {sampler!r}"
            )
        if sampler == "rrtconnect":  # the classical planner alone, same checks and time law
            fallback = "rrtconnect"
        if sampler == "consistency" and self.consistency is None:
            raise ValueError("this is a diffusion checkpoint: use sampler='diffusion'")
        if fallback is None:
            fallback = pc.fallback if anytime else "none"
        if fallback not in ("none", "rrtconnect"):
            raise ValueError(f"fallback must be 'none' or 'rrtconnect', got {fallback!r}")
        n = self.eval_cfg.n_candidates if n is None else int(n)
        if n < 1:
            raise ValueError(f"n_candidates must be >= 1, got {n}")
        if deadline_ms is None:
            deadline_ms = pc.deadline_ms if anytime else 0.0
        if deadline_ms < 0:
            raise ValueError(f"deadline_ms must be >= 0 (0 = none), got {deadline_ms}")
        first = min(pc.first_candidates, n) if anytime else n
        refine_on = self.refine_cfg.enabled if refine is None else bool(refine)
        return _Call(
            n=n,
            rounds=(first, n - first) if first < n else (n,),
            sampler=sampler,
            steps=self._timesteps(steps) if sampler == "consistency" else None,
            seed=int(seed) if seed is not None else self.eval_cfg.seed,
            fallback=fallback,
            refine=refine_on,
            deadline_ms=float(deadline_ms),
            anytime=bool(anytime),
            order=("fallback",)
            if sampler == "rrtconnect"
            else tuple(
                st
                for st in (pc.order if anytime else _EXHAUSTIVE_ORDER)
                if (st != "refine" or refine_on) and (st != "fallback" or fallback != "none")
            ),
            cfg=pc,
        )

    def _goal_stage(
        self, scene: Scene, call: _Call, clock: Clock, warm: WarmStart | None = None
    ) -> _Job:
        """Stage ``ik``: the start on the meshes (a bad one raises), the IK goal (the valid
        solution closest to ``warm.q_goal_near`` when given)."""
        job = _Job(scene=scene, sampler=call.sampler)
        with clock.stage("ik", [job.timing]):
            job.warnings = self.check_scene(scene)
            job.ik = self.solve_goal_result(scene, call.seed, stop=clock.expired)
        job.q_goal = job.ik.q if job.ik.success else None
        if job.q_goal is not None and warm is not None and warm.q_goal_near is not None:
            sols = job.ik.solutions
            near = np.abs(sols - np.asarray(warm.q_goal_near)).max(axis=1)
            job.q_goal = sols[int(np.argmin(near))].copy()
        return job

    def _warm_stage(
        self, job: _Job, warm: WarmStart, call: _Call, gen: torch.Generator, clock: Clock
    ) -> None:
        """Stage ``warm_start``: the prior (its ends set) and its SDEdit copies, checked
        like a sampled round (the prior first)."""
        with clock.stage("warm_start", [job.timing]):
            prior = np.asarray(warm.prior, float)
            if prior.shape != (self.diffusion.horizon, 6):
                raise ValueError(
                    f"warm.prior must be [{self.diffusion.horizon}, 6], got {list(prior.shape)}"
                )
            q = torch.as_tensor(prior, dtype=torch.float32, device=self.device)[None].clone()
            q[0, 0] = torch.as_tensor(job.scene.q_start, dtype=torch.float32)
            q[0, -1] = torch.as_tensor(job.q_goal, dtype=torch.float32)
            if warm.sdedit > 0 and self.consistency is not None:
                cond = Condition.from_scenes([job.scene], job.q_goal[None]).to(self.device)
                res = sample(
                    self.consistency,
                    cond,
                    warm.sdedit,
                    generator=gen,
                    timesteps=(int(warm.timestep),),
                    precision=self.eval_cfg.precision,
                    init=q,
                )
                more = smoothing_projection(res.trajectories[0], self.smooth_cfg.modes)
                q = torch.cat([q, more.to(q.dtype)])
            raw = q.double().cpu().numpy()
            raw[0, -1] = job.q_goal  # the prior aims at this goal, inpainted or not
            job.add(q, self._fix_ends(raw, job.scene, job.q_goal))
        self._check_stage(job, call, clock)

    def _sample_stage(
        self, jobs: list[_Job], size: int, call: _Call, gen: torch.Generator, clock: Clock
    ) -> None:
        """Stage ``sampling``: ``size`` more candidates for each of ``jobs``, one batched
        sampler call (smoothing projection, exact start and inpainted goal)."""
        dev = self.device
        with clock.stage("sampling", [j.timing for j in jobs]):
            cond = Condition.from_scenes(
                [j.scene for j in jobs], np.stack([j.q_goal for j in jobs])
            ).to(dev)
            cost = constraint_cost(self.collision, cond.repeat(size))
            stats: dict[str, float] = {}
            in_loop = self.smooth_cfg.modes if self.smooth_cfg.in_sampler else 0
            opts = {"cost": cost, "generator": gen, "stats": stats, "smooth_modes": in_loop}
            opts["precision"] = self.eval_cfg.precision
            if call.sampler == "consistency":
                res = sample(
                    self.consistency,
                    cond,
                    size,
                    guidance=self.cm_guidance,
                    timesteps=call.steps,
                    **opts,
                )
            else:
                res = sample(self.diffusion, cond, size, guidance=self.guidance, **opts)
            q = res.trajectories.reshape(len(jobs) * size, *res.trajectories.shape[2:])
            q = smoothing_projection(q, self.smooth_cfg.modes)
            raw = q.double().cpu().numpy().reshape(len(jobs), size, *q.shape[1:])
            for j in jobs:
                if call.anytime and call.cfg.line_candidate and j.q is None:
                    line = np.linspace(j.scene.q_start, j.q_goal, q.shape[1])[None]
                    j.add(torch.as_tensor(line, dtype=q.dtype, device=q.device), line)
            for k, j in enumerate(jobs):
                j.add(q[k * size : (k + 1) * size], self._fix_ends(raw[k], j.scene, j.q_goal))
                j.timing["guidance"] = j.timing.get("guidance", 0.0) + 1e3 * stats.get(
                    "guidance_s", 0.0
                ) / len(jobs)

    def _check_stage(self, job: _Job, call: _Call, clock: Clock, reserve_ms: float = 0.0) -> None:
        """Stage ``checks``: strict checks of the job's unchecked candidates in selection
        order, until the first pass (or the deadline); in a timed call the pass must also be
        timed by the time law (stage ``time_law``), else the search goes on."""
        job.selection, job.motion = self._select_timed(
            job, job.cands, job.invalid, call, clock, reserve_ms
        )
        job.invalid = job.selection.checked & ~job.selection.strict

    def _select_timed(
        self,
        job: _Job,
        cands: np.ndarray,
        invalid: np.ndarray | None,
        call: _Call,
        clock: Clock,
        reserve_ms: float = 0.0,
    ) -> tuple[Selection, Motion | None]:
        """The early-exit selection of ``cands [n, T, 6]`` whose motion the time law
        accepts: a strictly valid candidate whose timed motion is rejected (it leaves the
        checked path's clearance, or cannot be timed) is not a failed plan: it counts as
        invalid (the reason kept in ``job.time_rejected``) and the checks go on with the
        next one, within the deadline. Returns the selection and the motion (None when
        nothing passes, or in an untimed call)."""
        while True:
            with clock.stage("checks", [job.timing]):
                sel = self._check(
                    job.scene, cands, False, known_invalid=invalid, stop=clock.test(reserve_ms)
                )
            b = sel.best_strict
            if b < 0 or not call.timed:
                return sel, None
            with clock.stage("time_law", [job.timing]):
                motion, why = timed_motion(
                    self.collision, cands[b], job.scene.capsules, self.exec_cfg, call.rate_hz
                )
            if motion is not None:
                return sel, motion
            job.time_rejected.append(why)
            strict = sel.strict.copy()
            strict[b] = False
            sel = dataclasses.replace(sel, strict=strict, best_strict=-1)
            invalid = sel.checked & ~sel.strict
            if invalid.all() or clock.expired(reserve_ms):
                return sel, None

    def _refine_stage(
        self, jobs: list[_Job], call: _Call, clock: Clock, reserve_ms: float = 0.0
    ) -> None:
        """Stage ``refinement`` for scenes with no passing candidate: the
        ``refine.candidates`` lowest-cost candidates of each, refined together
        (:func:`hatraj.planner.refinement.refine_trajectories`; the anytime call stops at
        the deadline or when the cost stops improving), then checked again."""
        cfg = self.refine_cfg
        dev = self.device
        with clock.stage("refinement", [j.timing for j in jobs]):
            picks, qs = [], []
            for j in jobs:
                m = len(j.q)
                cond = Condition.from_scenes([j.scene], j.q_goal[None]).to(dev)
                with torch.no_grad():
                    c = constraint_cost(self.collision, cond.repeat(m))(j.q)
                k = m if cfg.candidates < 0 else min(cfg.candidates, m)
                pick = torch.argsort(c)[:k]
                picks.append(pick)
                qs.append(j.q[pick])
            cond = Condition.from_scenes(
                [j.scene for j in jobs], np.stack([j.q_goal for j in jobs])
            ).to(dev)
            rows = torch.cat(
                [torch.full((len(p),), i, dtype=torch.long) for i, p in enumerate(picks)]
            ).to(dev)
            cost = constraint_cost(self.collision, cond).subset(rows)
            anytime = {}
            if call.anytime:
                anytime = {
                    "stop": clock.test(reserve_ms),
                    "patience": call.cfg.refine_patience,
                    "min_improvement": call.cfg.refine_min_improvement,
                }
            better = refine_trajectories(
                torch.cat(qs), cost, cfg, fixed_goal=bool(self.diffusion.inpaint_goal), **anytime
            )
            start = 0
            for j, pick in zip(jobs, picks):
                new = better[start : start + len(pick)].double().cpu().numpy()
                start += len(pick)
                j.unrefined = j.cands.copy()
                idx = pick.cpu().numpy()
                j.cands[idx] = self._fix_ends(new, j.scene, j.q_goal)
                j.q = j.q.clone()
                j.q[pick] = better[start - len(pick) : start].to(j.q.dtype)
                j.invalid[idx] = False
                j.refined = True
        for j in jobs:
            self._check_stage(j, call, clock, reserve_ms)

    def _fallback_stage(self, job: _Job, call: _Call, clock: Clock) -> None:
        """Stage ``fallback``: OMPL RRTConnect + shortcut from the start to the IK goal on the
        one verdict (within the time left), resampled to T waypoints; its projections on
        ``planner.fallback_modes`` sine modes and the path itself are the new candidates
        (checked like the sampled ones: the smoothest valid one is kept). A start inside
        the clearance margin is first left along a short straight move that never closes in
        (:func:`hatraj.robot.escape.margin_escape`); OMPL plans from its end."""
        from hatraj.data.ompl_planning import plan_path, seed_ompl
        from hatraj.data.trajectory import resample_path

        gen = self.gen_cfg
        with clock.stage("fallback", [job.timing]):
            if not self._ompl_seeded:
                seed_ompl(self.eval_cfg.seed, strict=False)
                self._ompl_seeded = True
            q0, qg = np.asarray(job.scene.q_start, float), job.q_goal
            caps = job.scene.capsules
            prefix = q0[None]
            if not self.collision.is_valid(q0, caps):
                rng = np.random.default_rng([call.seed, zlib.crc32(job.scene.scene_id.encode())])
                prefix = margin_escape(
                    self.collision, q0, caps, self.planner_cfg.escape_steps,
                    self.planner_cfg.escape_directions, rng,
                )  # fmt: skip
                if prefix is None:
                    job.fallback_failure = (
                        "no straight move out of the start's clearance margin that never "
                        "closes in (planner.escape_steps, planner.escape_directions)"
                    )
                    return
            q_from = prefix[-1]
            a, b = (qg, q_from) if gen.plan_reversed else (q_from, qg)
            res = plan_path(
                self.collision,
                caps,
                a,
                b,
                "rrtconnect",
                max_iterations=self.eval_cfg.rrtconnect_iterations,
                range_=0.0,
                goal_bias=gen.goal_bias,
                shortcut=True,
                smooth_bspline=False,
                stop_at_first=True,
                time_limit_s=clock.left_s() if clock.bounded else None,
            )
            if res.path is None:
                job.fallback_failure = f"RRTConnect found no path ({res.reason})"
                return
            path = res.path[::-1] if gen.plan_reversed else res.path
            path = np.concatenate([prefix[:-1], path])
            raw = resample_path(path, gen.horizon, gen.resample)
            raw[0], raw[-1] = q0, qg
            # the path low-passed in its lowest sine modes (smooth, as the sampled
            # candidates are), the shortcut path itself last: checked smoothest first
            q = torch.as_tensor(raw, dtype=torch.float64)[None]
            cands = [
                smoothing_projection(q, m)[0].numpy() for m in self.planner_cfg.fallback_modes
            ]
            cands.append(raw)
            fb = np.stack(cands)
        chk, motion = self._select_timed(job, fb, None, call, clock)
        if chk.best_strict >= 0:
            job.use_fallback(fb, chk, motion)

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

    def _fix_ends(self, cands: np.ndarray, scene: Scene, q_goal: np.ndarray) -> np.ndarray:
        """Bit-exact start (and inpainted goal) on candidates ``[n, T, 6]``, in place (the
        samplers work in float32)."""
        cands[:, 0] = scene.q_start
        if self.diffusion.inpaint_goal:
            cands[:, -1] = q_goal
        return cands

    def _check(
        self,
        scene: Scene,
        cands: np.ndarray,
        full: bool,
        known_invalid: np.ndarray | None = None,
        stop=None,
    ) -> Selection:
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
            known_invalid=known_invalid,
            stop=stop,
        )
