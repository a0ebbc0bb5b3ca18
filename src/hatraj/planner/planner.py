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
    ExecutionConfig,
    Params,
    PlannerConfig,
    RobotConfig,
    from_params,
)
from hatraj.core.sources import checkpoint_params
from hatraj.data.scene import Scene, SceneError
from hatraj.learning.consistency import ConsistencyModel
from hatraj.learning.ddpm import (
    DiffusionModel,
    safe_load_checkpoint,
    stored_params,
    stored_section,
)
from hatraj.planner.clock import Clock
from hatraj.planner.stages import Stages
from hatraj.planner.state import (
    _CALL_STAGES,
    _EXHAUSTIVE_ORDER,
    PlanResult,
    WarmStart,
    _Call,
    _Job,
    resolve_device,
)
from hatraj.robot.collision import REASONS, CollisionModel
from hatraj.robot.factory import make_collision_model
from hatraj.robot.ik import IKResult, solve_ik
from hatraj.robot.kinematics import forward_kinematics

__all__ = ["PlanResult", "Planner", "WarmStart", "resolve_device"]


class Planner(Stages):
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
        self.correct_cfg = params.correction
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
        p = checkpoint_params(stored_params(hp), path, params, overrides)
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
        # at the first batch's size: a first network call at a new batch shape pays for its
        # kernels' set-up (tens of ms, seconds on a loaded CPU) inside the user's call
        n_first = max(self.planner_cfg.first_candidates, 1)
        self.plan(scene, n_candidates=n_first, sampler=sampler, deadline_ms=0.0, fallback="none")
        # the steps a free scene never reaches: the correction's compiled hinge and one
        # refinement iteration (their first use cost a call up to 2 s past its deadline)
        from hatraj.learning.condition import Condition
        from hatraj.planner.correction import hinge_cost
        from hatraj.planner.refinement import refine_trajectories
        from hatraj.sampling.guidance import constraint_cost

        line = np.linspace(up, up + 0.3, self.diffusion.horizon)
        hinge_cost(self.collision, line, far, self.correct_cfg.margin)
        # and the refinement's rates (ranking, one cost evaluation) at its usual size: an
        # anytime call starts no refinement that could not finish one iteration in time
        n = max(self.refine_cfg.candidates, 1)
        lines = np.repeat(line[None], 8 * n, axis=0)
        t0 = time.perf_counter()
        hinge_cost(self.collision, lines, far, self.correct_cfg.margin)
        rank_s = time.perf_counter() - t0
        cond = Condition.from_scenes([scene], (up + 0.3)[None]).to(self.device)
        q = torch.as_tensor(lines[:n], dtype=torch.float32, device=self.device)
        cost = constraint_cost(self.collision, cond).subset(torch.zeros(n, dtype=torch.long))
        evals: list[float] = []
        refine_trajectories(
            q,
            cost,
            self.refine_cfg,
            iterations=1,
            stop=lambda: False,
            eval_s=evals,
            limits=(self.collision.lower, self.collision.upper),
        )
        self._measured_refine(rank_s, len(lines), evals, n)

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
            lo, hi = self.collision.lower, self.collision.upper
            out = [
                f"{name} = {v:.4f} rad not in [{a:.4f}, {b:.4f}]"
                for name, v, a, b in zip(self.collision.chain.joint_names, q[0], lo, hi)
                if not a <= v <= b
            ]
            raise SceneError(
                f"scene '{scene.scene_id}': 'q_start' is outside the joint limits of "
                f"robot.urdf ({'; '.join(out)}); give a start within them"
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
        execution: ExecutionConfig | None = None,
        start_velocity: np.ndarray | None = None,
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
        ``warm_start``); ``anytime_cfg``: the anytime settings instead of ``planner:``;
        ``execution``: the time law's settings instead of ``execution:`` and
        ``start_velocity [6]`` (rad/s) the robot's velocity at every scene's start (a
        replan's switch state; None: at rest), so that a selection whose motion the time law
        rejects falls through to the next candidate there too."""
        call = self._call(
            n_candidates, sampler, steps, seed, fallback, refine, deadline_ms, anytime,
            anytime_cfg,
        )  # fmt: skip
        if start_velocity is not None:
            start_velocity = np.asarray(start_velocity, dtype=float)
            if start_velocity.shape != (6,):
                raise ValueError(f"start_velocity must be [6] rad/s, got {start_velocity.shape}")
        call = dataclasses.replace(
            call, timed=bool(timed), rate_hz=rate_hz, execution=execution,
            start_velocity=start_velocity,
        )  # fmt: skip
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
        # the first batch's checks, too, leave the fallback its reserve (a start inside the
        # clearance margin makes each check slow: unreserved, they took the whole deadline)
        reserve0 = call.cfg.fallback_reserve_ms if "fallback" in call.order else 0.0
        if (  # the line first: where it passes (it would be chosen) the network is not run
            call.anytime and call.cfg.line_candidate and call.cfg.line_first
            and not full_check and call.sampler != "rrtconnect"
        ):  # fmt: skip
            for j in todo:
                if j.q is None and not clock.expired():
                    self._line_stage(j, call, clock, reserve0)
            todo = [j for j in live if not j.found]
        if call.sampler != "rrtconnect" and todo and not clock.expired():
            self._sample_and_check(todo, first, call, gen, clock, reserve0)
        for k, step in enumerate(call.order):
            todo = [j for j in live if not j.found]
            later = call.order[k + 1 :]
            reserve = call.cfg.fallback_reserve_ms if "fallback" in later else 0.0
            if not todo or clock.expired():
                break
            if clock.expired(reserve):  # no time for this step: on to the fallback
                continue
            if step == "more_candidates" and rest:
                self._sample_and_check(
                    todo, rest[0], call, gen, clock, reserve, call.cfg.round_size
                )
            elif step == "correct":
                self._correct_stage(todo, call, clock, reserve)
            elif step == "other_goals":
                self._other_goals_stage(todo, first, call, gen, clock, reserve)
            elif step == "escape":
                self._escape_stage(todo, first, call, gen, clock, reserve)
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
        round_size: int = 0,
    ) -> None:
        """``size`` more candidates a scene, sampled (one batched network call) and checked;
        with ``round_size`` > 0 (``more_candidates``: ``planner.round_size``) in rounds of at
        most that many a scene while a scene has none that passes and the clock (less
        ``reserve_ms``) allows: a scene stops at the first round with a pass, and the deadline
        is tested between network calls (one call is not interruptible)."""
        left = size
        while left > 0 and jobs:
            n = min(round_size, left) if round_size > 0 else left
            self._sample_stage(jobs, n, call, gen, clock)
            for j in jobs:
                self._check_stage(j, call, clock, reserve_ms)
            left -= n
            jobs = [j for j in jobs if not j.found]
            if clock.expired(reserve_ms):
                return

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
