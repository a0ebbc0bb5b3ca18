"""The stages of a planner call, top to bottom (a mixin of
:class:`hatraj.planner.planner.Planner`): the IK goal, the warm start, sampling, the strict
checks with the time law inside them, refinement and the RRTConnect fallback (the result:
:mod:`hatraj.planner.result`).
Each stage reads and writes one scene's ``_Job`` under the call's ``Clock`` (the deadline
and the stage timers in one place, :mod:`hatraj.planner.clock`)."""

from __future__ import annotations

import dataclasses
import time
import zlib

import numpy as np
import torch

from hatraj.data.scene import Scene
from hatraj.execution import Motion, timed_motion
from hatraj.learning.condition import Condition
from hatraj.planner.clock import Clock
from hatraj.planner.correction import correct_candidates, least_colliding
from hatraj.planner.refinement import refine_trajectories
from hatraj.planner.result import ResultStage
from hatraj.planner.selection import (
    Selection,
    check_and_select,
)
from hatraj.planner.state import WarmStart, _Call, _Job
from hatraj.robot.escape import margin_escape
from hatraj.robot.kinematics import joint_turns, nearest_turn
from hatraj.sampling import constraint_cost, sample, smoothing_projection

__all__ = ["Stages"]


class Stages(ResultStage):
    """The stage methods of :class:`~hatraj.planner.planner.Planner` (they read its models,
    collision model and params)."""

    def _goal_stage(
        self, scene: Scene, call: _Call, clock: Clock, warm: WarmStart | None = None
    ) -> _Job:
        """Stage ``ik``: the start on the meshes (a bad one raises), the IK goal (the valid
        solution closest to ``warm.q_goal_near`` when given, each joint turned the shorter
        way round to it within the limits)."""
        job = _Job(scene=scene, sampler=call.sampler)
        with clock.stage("ik", [job.timing]):
            job.warnings = self.check_scene(scene)
            job.ik = self.solve_goal_result(scene, call.seed, stop=clock.expired)
        job.q_goal = job.ik.q if job.ik.success else None
        if job.q_goal is not None and warm is not None and warm.q_goal_near is not None:
            ref = np.asarray(warm.q_goal_near, float)
            lo, hi = self.collision.lower, self.collision.upper
            sols = np.stack([nearest_turn(q, ref, lo, hi) for q in job.ik.solutions])
            near = np.abs(sols - ref).max(axis=1)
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
                    self._add_line(j)
            for k, j in enumerate(jobs):
                j.add(q[k * size : (k + 1) * size], self._fix_ends(raw[k], j.scene, j.q_goal))
                j.timing["guidance"] = j.timing.get("guidance", 0.0) + 1e3 * stats.get(
                    "guidance_s", 0.0
                ) / len(jobs)

    def _line_stage(self, job: _Job, call: _Call, clock: Clock, reserve_ms: float = 0.0) -> None:
        """The straight joint line start -> IK goal alone, checked (and timed) before any
        sampling (``planner.line_first``): the smoothest candidate, chosen wherever it
        passes, so a call whose line passes returns the plan it would return after the first
        batch without running the network."""
        self._add_line(job)
        self._check_stage(job, call, clock, reserve_ms)

    def _add_line(self, job: _Job) -> None:
        """The straight joint line start -> IK goal ``[1, T, 6]`` joins the job's
        candidates."""
        line = np.linspace(job.scene.q_start, job.q_goal, self.diffusion.horizon)[None]
        job.add(torch.as_tensor(line, dtype=torch.float32, device=self.device), line)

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
                    self.collision, cands[b], job.scene.capsules,
                    call.execution or self.exec_cfg, call.rate_hz, call.start_velocity,
                )  # fmt: skip
            if motion is not None:
                return sel, motion
            job.time_rejected.append(why)
            strict = sel.strict.copy()
            strict[b] = False
            sel = dataclasses.replace(sel, strict=strict, best_strict=-1)
            invalid = sel.checked & ~sel.strict
            if invalid.all() or clock.expired(reserve_ms):
                return sel, None

    def _correct_stage(
        self, jobs: list[_Job], call: _Call, clock: Clock, reserve_ms: float = 0.0
    ) -> None:
        """Stage ``correction``: each job's failed candidates not corrected before pushed out
        of the margin on the compiled capsule distances
        (:func:`hatraj.planner.correction.correct_candidates`; start and goal fixed), the
        copies added and checked like a sampled round (a second ``correct`` in
        ``planner.order``, after ``more_candidates``, corrects the new round only)."""
        for j in jobs:
            todo = None if j.invalid is None else j.invalid & ~j.corrected
            if j.q is None or todo is None or not todo.any() or clock.expired(reserve_ms):
                continue
            with clock.stage("correction", [j.timing]):
                cfg = self.correct_cfg
                idx = np.nonzero(todo)[0]
                idx = idx[
                    least_colliding(
                        self.collision, j.cands[idx], j.scene.capsules, cfg.candidates,
                        cfg.margin,
                    )
                ]  # fmt: skip
                j.corrected[idx] = True
                fixed = correct_candidates(
                    self.collision, j.cands[idx], j.scene.capsules, cfg,
                    stop=clock.test(reserve_ms),
                )  # fmt: skip
                fixed[:, 0], fixed[:, -1] = j.scene.q_start, j.q_goal
                q = torch.as_tensor(fixed, dtype=j.q.dtype, device=j.q.device)
                j.add(q, fixed, corrected=True)
            self._check_stage(j, call, clock, reserve_ms)

    def _escape_prefix(self, job: _Job, call: _Call) -> np.ndarray | None:
        """The job's way out of a start inside the clearance margin, found once a call
        (:func:`hatraj.robot.escape.margin_escape`, seeded by the call and the scene):
        ``[2, 6]`` (the start, then a strictly valid configuration), ``[1, 6]`` (the start,
        strictly valid already) or None (no straight move that never closes in)."""
        if job.escape is None and not job.escape_failure:
            q0, caps = np.asarray(job.scene.q_start, float), job.scene.capsules
            if self.collision.is_valid(q0, caps):
                job.escape = q0[None]
            else:
                rng = np.random.default_rng([call.seed, zlib.crc32(job.scene.scene_id.encode())])
                job.escape = margin_escape(
                    self.collision, q0, caps, self.planner_cfg.escape_steps,
                    self.planner_cfg.escape_directions, rng,
                )  # fmt: skip
                if job.escape is None:
                    job.escape_failure = (
                        "no straight move out of the start's clearance margin that never "
                        "closes in (planner.escape_steps, planner.escape_directions)"
                    )
        return job.escape

    def _escape_stage(
        self,
        jobs: list[_Job],
        size: int,
        call: _Call,
        gen: torch.Generator,
        clock: Clock,
        reserve_ms: float = 0.0,
    ) -> None:
        """Stage ``escape``: for each job whose start is inside the clearance margin (a
        start near the table, the robot itself or a person: its candidates must leave it
        without closing in), the straight way out the fallback would take
        (:meth:`_escape_prefix`), then a first batch sampled from its end (its line and
        ``size`` candidates, one network call for all): each candidate is the way out
        followed by the batch's path, its first interior waypoint dropped (``T`` waypoints,
        the start exact), checked like the others. Where the start is strictly valid, or
        no way out exists, the step does nothing."""
        subs: list[tuple[_Job, _Job]] = []
        for j in jobs:
            if j.found or clock.expired(reserve_ms):
                continue
            with clock.stage("checks", [j.timing]):
                prefix = self._escape_prefix(j, call)
            if prefix is None or len(prefix) < 2:
                continue
            scene = dataclasses.replace(j.scene, q_start=prefix[-1].copy())
            sub = _Job(scene=scene, sampler=j.sampler, warnings=j.warnings, ik=j.ik)
            sub.q_goal, sub.timing = j.q_goal, j.timing
            subs.append((j, sub))
        if not subs:
            return
        self._sample_stage([sub for _, sub in subs], size, call, gen, clock)
        for j, sub in subs:
            if clock.expired(reserve_ms):
                return
            q0 = np.asarray(j.scene.q_start, float)
            cands = np.concatenate(
                [np.broadcast_to(q0, (len(sub.cands), 1, 6)), sub.cands[:, :1], sub.cands[:, 2:]],
                axis=1,
            )
            q = torch.as_tensor(cands, dtype=sub.q.dtype, device=sub.q.device)
            j.add(q, self._fix_ends(cands, j.scene, j.q_goal))
            self._check_stage(j, call, clock, reserve_ms)

    def _other_goals_stage(
        self,
        jobs: list[_Job],
        size: int,
        call: _Call,
        gen: torch.Generator,
        clock: Clock,
        reserve_ms: float = 0.0,
    ) -> None:
        """Stage ``other_goals``: the same goal pose reached by another IK solution. For each
        job, its next ``planner.goal_alternatives`` distinct valid solutions (by
        manipulability: :attr:`IKResult.solutions`) each get a first batch (the line and
        ``size`` candidates), checked like the first; a job with a pass adopts that goal and
        its candidates (the best goal's candidates are dropped), else it keeps its own for
        the later steps. The first ``planner.goal_alternatives_first`` alternatives are
        sampled in one batched network call, the others in a second only for the jobs none
        of those plans (0: all in one call); with ``planner.line_first`` and one
        alternative first, its line is checked before its batch is sampled (where it
        passes, it would be chosen). Either way a job adopts the first alternative, by
        rank, with a pass.
        Where the best goal is boxed in (every candidate and RRTConnect fail toward it),
        another branch of the arm is usually free: ``reports/levers/goal_alternatives.md``."""
        subs: list[tuple[int, _Job, _Job]] = []
        for j in jobs:
            for rank, g in enumerate(self._alternatives(j, call)):
                sub = _Job(scene=j.scene, sampler=j.sampler, warnings=j.warnings, ik=j.ik)
                sub.q_goal, sub.timing = g.copy(), j.timing  # one clock for the job
                subs.append((rank, j, sub))
        first = call.cfg.goal_alternatives_first
        groups = [subs] if first <= 0 else [
            [x for x in subs if x[0] < first], [x for x in subs if x[0] >= first]
        ]  # fmt: skip
        line = call.anytime and call.cfg.line_candidate and call.cfg.line_first and first == 1
        for k, group in enumerate(groups):
            todo = [(j, sub) for _, j, sub in group if not j.found]
            if not todo or clock.expired(reserve_ms):
                return
            if line and k == 0:  # one alternative a job: its line, then its batch
                for j, sub in todo:
                    if not j.found and not clock.expired(reserve_ms):
                        self._line_stage(sub, call, clock, reserve_ms)
                        self._adopt(j, sub)
                todo = [(j, sub) for j, sub in todo if not j.found]
                if not todo or clock.expired(reserve_ms):
                    return
            self._sample_stage([sub for _, sub in todo], size, call, gen, clock)
            for j, sub in todo:
                if j.found or clock.expired(reserve_ms):
                    continue
                self._check_stage(sub, call, clock, reserve_ms)
                self._adopt(j, sub)

    @staticmethod
    def _adopt(job: _Job, sub: _Job) -> None:
        """``job`` takes the goal and the candidates of ``sub`` (an alternative goal's job)
        when one of them passed."""
        if sub.found:
            for f in ("q_goal", "q", "cands", "invalid", "corrected", "selection", "motion"):
                setattr(job, f, getattr(sub, f))
            job.time_rejected += sub.time_rejected

    def _alternatives(self, job: _Job, call: _Call) -> list[np.ndarray]:
        """The IK's other distinct valid solutions of the job's goal pose, best first (at most
        ``planner.goal_alternatives``; none without an IK result), and with
        ``planner.turned_goal`` first or last the goal turned nearest the start (each joint
        the shorter way round within the limits, :func:`nearest_turn`) where it differs."""
        if job.ik is None or job.q_goal is None:
            return []
        sols = [q for q in job.ik.solutions if not np.array_equal(q, job.q_goal)]
        sols = sols[: call.cfg.goal_alternatives]
        if call.cfg.turned_goal != "none":
            lo, hi = self.collision.lower, self.collision.upper
            turned = nearest_turn(job.q_goal, np.asarray(job.scene.q_start, float), lo, hi)
            if not np.array_equal(turned, job.q_goal):
                sols = [turned, *sols] if call.cfg.turned_goal == "first" else [*sols, turned]
        return sols

    def _refine_stage(
        self, jobs: list[_Job], call: _Call, clock: Clock, reserve_ms: float = 0.0
    ) -> None:
        """Stage ``refinement`` for scenes with no passing candidate: the
        ``refine.candidates`` lowest-cost candidates of each, refined together
        (:func:`hatraj.planner.refinement.refine_trajectories`; the anytime call stops at
        the deadline or when the cost stops improving), then checked again. An anytime call
        does not start it when the time left (less ``reserve_ms``) cannot hold the ranking and
        one L-BFGS iteration (two cost evaluations) at this planner's measured rates
        (:meth:`refine_cost_ms`): an iteration the deadline interrupts is undone, so it
        would only have overrun the deadline (by up to 280 ms on a 2-core CPU)."""
        cfg = self.refine_cfg
        dev = self.device
        n_all = sum(len(j.cands) for j in jobs)
        n_ref = sum(len(j.cands) if cfg.candidates < 0 else min(cfg.candidates, len(j.cands))
                    for j in jobs)  # fmt: skip
        if call.anytime and clock.bounded:
            need = self.refine_cost_ms(n_all, n_ref)
            if need is not None and 1e3 * clock.left_s() - reserve_ms < need:
                return
        evals: list[float] = []
        with clock.stage("refinement", [j.timing for j in jobs]):
            picks, qs = [], []
            t0 = time.perf_counter()
            for j in jobs:  # the lowest-cost candidates: C on the compiled distances (a torch
                # C of every candidate took most of a deadline)
                best = least_colliding(
                    self.collision, j.cands, j.scene.capsules, cfg.candidates,
                    self.collision.cfg.cost_margin,
                )  # fmt: skip
                pick = torch.as_tensor(best, dtype=torch.long, device=dev)
                picks.append(pick)
                qs.append(j.q[pick])
            rank_s = time.perf_counter() - t0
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
                torch.cat(qs), cost, cfg, fixed_goal=bool(self.diffusion.inpaint_goal),
                eval_s=evals, limits=(self.collision.lower, self.collision.upper), **anytime,
            )  # fmt: skip
            self._measured_refine(rank_s, n_all, evals, n_ref)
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

    def refine_cost_ms(self, n_ranked: int, n_refined: int) -> float | None:
        """The expected ms of ranking ``n_ranked`` candidates and one L-BFGS iteration (two
        cost evaluations) on ``n_refined`` of them, from the rates measured so far (the
        warm-up's and every refinement's since); None before any was measured."""
        rates = getattr(self, "_refine_rates", None)
        if rates is None:
            return None
        return 1e3 * (rates[0] * n_ranked + 2.0 * rates[1] * n_refined)

    def _measured_refine(
        self, rank_s: float, n_ranked: int, evals: list[float], n_refined: int
    ) -> None:
        """Fold one refinement's ranking time and cost evaluations (s) into the per-candidate
        rates of :meth:`refine_cost_ms` (the mean of the old rate and the new one)."""
        if not evals or n_ranked <= 0 or n_refined <= 0:
            return
        new = (rank_s / n_ranked, float(np.mean(evals)) / n_refined)
        old = getattr(self, "_refine_rates", None)
        self._refine_rates = new if old is None else tuple(0.5 * (a + b) for a, b in zip(old, new))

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
            prefix = self._escape_prefix(job, call)
            if prefix is None:
                job.fallback_failure = job.escape_failure
                return
            q_from = prefix[-1]
            goals = [qg, *self._alternatives(job, call)]  # the goal set
            if call.cfg.goal_turns:  # and each with one joint turned the shorter way round
                lo, hi = self.collision.lower, self.collision.upper
                goals = [t for g in goals for t in (g, *joint_turns(g, lo, hi, q_from))]
            goals = np.stack(goals)
            a, b = (goals, q_from) if gen.plan_reversed else (q_from, goals)
            res = plan_path(
                self.collision,
                caps,
                a,
                b,
                "rrtconnect",
                max_iterations=self.eval_cfg.rrtconnect_iterations,
                range_=call.cfg.fallback_range,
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
            qg = path[-1].copy()  # the member of the goal set it reached, bit-exact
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
            job.q_goal = qg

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
