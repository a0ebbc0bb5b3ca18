"""Replanning for a moving human: one cycle of the closed loop (:func:`replan`), a layer
above the :class:`~hatraj.planner.planner.Planner` (it calls the planner; the planner never
imports it).

At observation time ``t`` the replan sees the human's capsules at ``t`` and estimates their
velocity from the observation one period earlier (nothing of the future); it plans for the
capsules swept at that constant velocity over ``follow.prediction_horizon_s`` (copies at
``follow.prediction_samples`` instants), toward the goal at ``t``, from the robot's state at
the switch sample ``i_s`` (one replanning period later: the new motion takes over when the
replan is done). While the hand reaches, the goal it aims at is the end of the reach fitted
to the goal's history (``follow.anticipation``, :mod:`hatraj.planner.anticipation`), and
the capsules are swept along that reach (slowing with it) instead of at constant velocity.
In order:

1. **keep**: the previous plan is kept while it ends within ``follow.keep_tolerance_*`` of
   the goal and its remaining commanded motion is strictly valid among the swept capsules;
2. **plan**: the :class:`Planner` with a :class:`WarmStart` (the previous plan's remainder
   from the current position, shifted onto the new IK goal on the same IK branch, first as
   is, then ``follow.warm_candidates`` SDEdit copies by one consistency step from
   ``follow.warm_timestep``), then fresh samples and the RRTConnect fallback within
   ``follow.deadline_ms``; the chosen path is timed from the current velocity and
   cross-faded into (:func:`hatraj.execution.junction.blend`, the shortest of
   ``follow.blend_s`` within the limits whose executed samples are strictly valid);
3. **hold**: else the previous motion, if still strictly valid (toward its old goal);
4. **brake**: else a stop along the executing path (:func:`~hatraj.execution.junction.brake`).

A robot at rest (braked, waiting) with no plan can afford a longer search: its deadline
doubles with each consecutive cycle that found none (``Replan.misses``), up to
``follow.rest_deadline_ms`` (the fallback's reserve scaled alike); a moving robot's replan
keeps ``follow.deadline_ms``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import TYPE_CHECKING

import numpy as np

from hatraj.core.config import ExecutionConfig, FollowConfig
from hatraj.data.scene import Scene, SceneError
from hatraj.data.trajectory import resample_path
from hatraj.execution.junction import Commanded, blend, brake, within_limits
from hatraj.planner.anticipation import anticipated_goal, reach_capsules
from hatraj.robot.kinematics import forward_kinematics, rotation_angle

if TYPE_CHECKING:
    from hatraj.planner.planner import Planner, PlanResult

__all__ = ["Replan", "predicted_capsules", "replan", "shifted_plan"]

# a robot this close to rest runs a new motion from rest itself: a step of 1e-3 rad/s and
# 0.1 rad/s^2 in one 8 ms tick is 0.1 rad/s^2 and 12.5 rad/s^3 (limits 15 and 500)
_NEAR_REST_V = 1e-3  # rad/s
_NEAR_REST_A = 0.1  # rad/s^2


@dataclasses.dataclass
class Replan:
    """The outcome of one replan: the commanded motion from the switch sample on and how it
    was chosen (``action``: ``keep``, ``plan``, ``hold`` or ``brake``)."""

    t: float  # s, the observation time
    switch: int  # the controller sample from which ``commanded`` runs
    commanded: Commanded
    path: np.ndarray | None  # [T, 6] rad: the geometric plan being followed (None: braking)
    q_goal: np.ndarray | None  # [6] rad: its goal configuration
    action: str
    ms: float  # wall time of the replan
    failure: str = ""  # why no new plan, when action is hold or brake
    plan: PlanResult | None = None
    obstacles: np.ndarray | None = None  # [M, 7] the swept capsules it was checked among
    misses: int = 0  # consecutive cycles up to this one without a new or kept plan
    deadline_ms: float = 0.0  # the planner deadline this replan ran under (0: not planned)
    anticipated: bool = False  # it aimed at the reach's fitted end, not the goal at t

    @property
    def kept_previous(self) -> bool:
        return self.action in ("keep", "hold")


def predicted_capsules(
    scene: Scene, t: float, horizon_s: float, samples: int, observed_dt: float
) -> np.ndarray:
    """The human's capsules ``[samples * n, 7]`` swept from ``t`` over ``horizon_s`` at the
    constant velocity seen between the observations at ``t - observed_dt`` and ``t``."""
    now = scene.at(t).capsules
    if scene.human_motion is None:
        return now
    before = scene.at(max(t - observed_dt, scene.human_motion.start)).capsules
    vel = (now - before) / max(observed_dt, 1e-9)
    vel[:, 6] = 0.0  # radii do not grow
    taus = np.linspace(0.0, horizon_s, samples)
    return np.concatenate([now + tau * vel for tau in taus])


def shifted_plan(
    path: np.ndarray, q_now: np.ndarray, q_goal: np.ndarray, horizon: int, mode: str
) -> np.ndarray:
    """The previous ``path [T, 6]``'s remainder from the waypoint nearest ``q_now`` (which
    replaces it), its end moved onto ``q_goal`` by a correction growing linearly along the
    remainder, resampled to ``horizon`` waypoints (``mode``: ``generate.resample``)."""
    k = int(np.argmin(np.abs(path - q_now).max(axis=1)))
    rest = np.concatenate([q_now[None], path[k + 1 :]]) if k + 1 < len(path) else q_now[None]
    if len(rest) < 2:
        rest = np.stack([q_now, q_now])
    seg = np.linalg.norm(np.diff(rest, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    w = s / s[-1] if s[-1] > 1e-12 else np.linspace(0.0, 1.0, len(rest))
    rest = rest + w[:, None] * (q_goal - rest[-1])[None]
    out = resample_path(rest, horizon, mode)
    out[0], out[-1] = q_now, q_goal
    return out


def _junctions(commanded: Commanded, motion, i_s: int, blend_s):
    """The commanded motions that switch to ``motion`` at sample ``i_s``, tried in turn: a
    robot at rest where the motion starts at rest runs the motion itself (no cross-fade:
    one into a motion timed near the acceleration limit exceeds it; "at rest" within
    ``_NEAR_REST_V`` / ``_NEAR_REST_A``, the step then judged by the limits like any
    junction), then the cross-fades of ``follow.blend_s`` (shortest first)."""
    q_c, v_c, a_c = commanded.state(i_s)
    v_m, a_m = motion.velocities[0], motion.accelerations[0]
    if (
        np.array_equal(motion.positions[0], q_c)
        and max(np.abs(v_c).max(), np.abs(v_m).max()) <= _NEAR_REST_V
        and max(np.abs(a_c).max(), np.abs(a_m).max()) <= _NEAR_REST_A
    ):  # at rest, or as good as (repeated brakes decay toward rest without reaching it)
        yield Commanded.from_motion(motion, i_s)
    for w in blend_s:
        yield blend(commanded, motion, i_s, w)


def _valid(planner: Planner, q: np.ndarray, obstacles: np.ndarray) -> bool:
    """Every commanded position ``q [N, 6]`` strictly valid (densified between samples)."""
    return bool(planner.collision.trajectories_verdict(q[None], obstacles, first=False)[0] < 0)


def _reaches(planner: Planner, q: np.ndarray, pos, rot, cfg: FollowConfig) -> bool:
    fk = forward_kinematics(planner.collision.chain, q)
    return bool(
        np.linalg.norm(fk.ee_pos - pos) <= cfg.keep_tolerance_m
        and math.degrees(float(rotation_angle(fk.ee_rot, rot))) <= cfg.keep_tolerance_deg
    )


def replan(
    planner: Planner,
    scene: Scene,
    t: float,
    commanded: Commanded,
    previous: Replan | None = None,
    cfg: FollowConfig | None = None,
    sampler: str = "consistency",
    stale: bool = False,
    at: float | None = None,
    execution: ExecutionConfig | None = None,
) -> Replan:
    """One replan (module doc) at observation time ``t`` (s) of the moving ``scene``;
    ``commanded``: the motion being executed (e.g. ``Commanded.at_rest(q_start, 0, rate)``
    first, then each replan's ``commanded``), ``previous``: the last replan (its path is
    the warm start); ``sampler="rrtconnect"``: the classical planner from scratch (no warm
    start) in the same loop; ``stale``: the human's track is stale (no recent frame from the
    body tracker): brake along the executing path; ``at``: the commanded motion's own time
    at ``t`` (s; a monitored robot's playhead, :mod:`hatraj.execution.playhead`; default
    ``t``); ``execution``: the time law's settings (default ``planner.exec_cfg``; a monitored
    cell times within the robot's limits only, ``separation: false``)."""
    tic = time.perf_counter()
    cfg = cfg or planner.params.follow
    ex = execution or planner.exec_cfg
    rate = commanded.rate_hz
    i_s = commanded.index((t if at is None else at) + 1.0 / cfg.rate_hz)
    if i_s < commanded.i0:
        raise ValueError(f"t = {t} s: the switch precedes the commanded motion's start")
    q_s, v_s, _ = commanded.state(i_s)
    a_before = commanded.state(i_s - 1)[2] if i_s - 1 >= commanded.i0 else None
    here = scene.at(t)
    goal = anticipated_goal(scene, t, cfg)  # the reach's fitted end while the hand reaches
    obs = reach_capsules(scene, t, goal, cfg.prediction_horizon_s, cfg.prediction_samples)
    if obs is None:  # no trusted reach: the constant-velocity sweep
        obs = predicted_capsules(
            scene, t, cfg.prediction_horizon_s, cfg.prediction_samples, 1.0 / cfg.rate_hz
        )
    tail = commanded.tail(i_s)
    checked = (  # the commanded motion was found valid among these very capsules
        previous is not None
        and previous.action in ("plan", "keep", "hold")
        and previous.obstacles is not None
        and np.array_equal(previous.obstacles, obs)
    )
    tail_valid = checked or _valid(planner, np.concatenate([q_s[None], tail.q]), obs)

    misses = previous.misses if previous is not None else 0
    at_rest = not np.any(v_s) and (a_before is None or not np.any(a_before))
    deadline = cfg.deadline_ms
    if at_rest and misses:
        deadline = min(cfg.deadline_ms * 2.0**misses, cfg.rest_deadline_ms)
    used = 0.0

    def done(cmd: Commanded, path, q_goal, action, failure="", plan=None) -> Replan:
        ms = 1e3 * (time.perf_counter() - tic)
        miss = 0 if action in ("keep", "plan") else misses + 1
        return Replan(
            t, i_s, cmd, path, q_goal, action, ms, failure, plan, obs, miss, used, goal.predicted
        )

    if stale:  # nothing recent is known of the person: stop along the path
        for b in cfg.brake_s:
            cmd = brake(commanded, i_s, b)
            if within_limits(a_before, cmd, ex):
                break
        return done(cmd, None, None, "brake", "the human's track is stale (no recent frame)")
    prev_path = previous.path if previous is not None else None
    prev_goal = previous.q_goal if previous is not None else None
    if (
        prev_path is not None
        and tail_valid
        and _reaches(planner, tail.q[-1], goal.position, goal.rotation, cfg)
    ):
        return done(tail, prev_path, prev_goal, "keep")
    failure = ""
    plan_scene = Scene(
        scene.scene_id, q_s, goal.position, goal.rotation, obs,
        [f"{n}@{k}" for k in range(cfg.prediction_samples) for n in here.capsule_names],
    )  # fmt: skip
    res = None
    try:
        from hatraj.planner.planner import WarmStart

        # the IK goal: on the previous goal's branch, else (follow.goal_choice: nearest)
        # the valid solution nearest the robot's configuration: the shortest motion
        near = prev_goal
        if near is None and cfg.goal_choice == "nearest":
            near = q_s
        warm = None if near is None else WarmStart(q_goal_near=near)
        if prev_path is not None and prev_goal is not None and sampler != "rrtconnect":
            warm = WarmStart(
                prior=shifted_plan(
                    prev_path, q_s, prev_goal, len(prev_path), planner.gen_cfg.resample
                ),
                sdedit=cfg.warm_candidates,
                timestep=cfg.warm_timestep,
                q_goal_near=prev_goal,
            )
        anytime = dataclasses.replace(
            planner.planner_cfg,
            deadline_ms=deadline,
            first_candidates=cfg.first_candidates,
            order=cfg.order,
            fallback_reserve_ms=cfg.fallback_reserve_ms * deadline / cfg.deadline_ms,
        )
        used = deadline
        # timed inside the call from the switch state: a candidate whose motion the time
        # law rejects falls through to the next one, then to the fallback, in the deadline
        res = planner.plan_batch(
            [plan_scene],
            sampler=sampler,
            rate_hz=rate,
            warm=[warm],
            anytime_cfg=anytime,
            fallback="rrtconnect",
            execution=ex,
            start_velocity=v_s,
        )[0]
        failure = res.failure
    except SceneError as exc:  # the human is (predicted) at the robot's current position
        failure = str(exc)
    if res is not None and res.motion is not None:  # a timed call: a plan has its motion
        for cmd in _junctions(commanded, res.motion, i_s, cfg.blend_s):
            if within_limits(a_before, cmd, ex) and _valid(planner, cmd.q, obs):
                return done(cmd, res.trajectory, res.q_goal, "plan", plan=res)
        failure = "no cross-fade into the new motion within the limits and valid"
    if tail_valid and prev_path is not None:
        return done(tail, prev_path, prev_goal, "hold", failure, res)
    for b in cfg.brake_s:
        cmd = brake(commanded, i_s, b)
        if within_limits(a_before, cmd, ex):
            break
    return done(cmd, None, None, "brake", failure, res)
