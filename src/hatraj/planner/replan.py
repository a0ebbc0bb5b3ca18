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

A robot whose switch state lies inside what it plans around (the person grown by a
monitored cell's margin, a predicted copy of the person, or the person itself who moved
into it) is never refused: at rest it first leaves along a straight move on which no close
pair closes in (:func:`hatraj.robot.escape.separation_escape`, ``follow.escape_steps``;
action **escape**, the motion from its end planned in the same cycle), while that way out
still opens up among the new capsules it is kept, and a moving one brakes first. A kept
plan that has brought the robot to rest at the goal, or whose tool is within
``follow.arrival_tolerance_m`` of where it ends, stays kept while the goal moves within
``follow.arrival_tolerance_*`` (hysteresis: a jittering tracked hand does not keep it
replanning on its last stretch or at rest).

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
from hatraj.execution.time_law import timed_motion
from hatraj.planner.anticipation import anticipated_goal, reach_capsules
from hatraj.robot.escape import opens_up, separation_escape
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
    escape_end: int = -1  # the sample where ``commanded``'s way out of a margin ends (-1: none)
    arrived: bool = False  # at rest at the end of a kept plan that reaches the goal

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
    """Every commanded position ``q [N, 6]`` strictly valid (densified between samples); a
    first position inside the clearance margin may be left as the strict path verdict
    lets a path leave it (never closing in)."""
    col = planner.collision
    first = not col.is_valid(q[0], obstacles)
    return bool(col.trajectories_verdict(q[None], obstacles, first=first)[0] < 0)


def _reaches(planner: Planner, q: np.ndarray, pos, rot, tol_m: float, tol_deg: float) -> bool:
    fk = forward_kinematics(planner.collision.chain, q)
    return bool(
        np.linalg.norm(fk.ee_pos - pos) <= tol_m
        and math.degrees(float(rotation_angle(fk.ee_rot, rot))) <= tol_deg
    )


def _arriving(planner: Planner, q: np.ndarray, tail: Commanded, cfg: FollowConfig) -> bool:
    """The tool at ``q [6]`` is within ``follow.arrival_tolerance_m`` of where the commanded
    ``tail`` ends: the last stretch of an approach, kept as at rest at the goal."""
    fk = forward_kinematics(planner.collision.chain, np.stack([q, tail.q[-1]]))
    return bool(np.linalg.norm(fk.ee_pos[0] - fk.ee_pos[1]) <= cfg.arrival_tolerance_m)


def _escaping(planner: Planner, commanded: Commanded, i_s: int, end: int, obs) -> bool:
    """The commanded way out of a margin from sample ``i_s`` to ``end`` still opens up
    among ``obs`` (:func:`hatraj.robot.escape.opens_up`, densified between samples) and
    the motion after it is strictly valid."""
    col = planner.collision
    n0, n1 = i_s - commanded.i0, end - commanded.i0
    way = commanded.q[n0 : n1 + 1]
    if len(way) >= 2 and not opens_up(col, col.densify(way[None])[0], obs, col.cfg.margin_slack):
        return False
    after = commanded.q[n1:]
    return len(after) < 2 or _valid(planner, after, obs)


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
        and previous.escape_end < i_s
        and previous.obstacles is not None
        and np.array_equal(previous.obstacles, obs)
    )
    col = planner.collision
    inside = not checked and not col.is_valid(q_s, obs)  # in what it plans around
    escaping = inside and previous is not None and previous.escape_end >= i_s
    if escaping:  # on its way out of a margin: the rest of the way must still open up
        tail_valid = _escaping(planner, commanded, i_s, previous.escape_end, obs)
    else:
        tail_valid = checked or _valid(planner, np.concatenate([q_s[None], tail.q]), obs)

    misses = previous.misses if previous is not None else 0
    at_rest = not np.any(v_s) and (a_before is None or not np.any(a_before))
    near_rest = np.abs(v_s).max() <= _NEAR_REST_V and (
        a_before is None or np.abs(a_before).max() <= _NEAR_REST_A
    )
    deadline = cfg.deadline_ms
    if at_rest and misses:
        deadline = min(cfg.deadline_ms * 2.0**misses, cfg.rest_deadline_ms)
    used = 0.0

    def done(cmd: Commanded, path, q_goal, action, failure="", plan=None, esc=-1) -> Replan:
        ms = 1e3 * (time.perf_counter() - tic)
        miss = 0 if action in ("keep", "plan", "escape") else misses + 1
        arrived = action == "keep" and at_rest and i_s >= cmd.end
        return Replan(
            t, i_s, cmd, path, q_goal, action, ms, failure, plan, obs, miss, used,
            goal.predicted, esc, arrived,
        )  # fmt: skip

    def brake_here(failure: str, plan=None) -> Replan:
        for b in cfg.brake_s:
            cmd = brake(commanded, i_s, b)
            if within_limits(a_before, cmd, ex):
                break
        return done(cmd, None, None, "brake", failure, plan)

    if stale:  # nothing recent is known of the person: stop along the path
        return brake_here("the human's track is stale (no recent frame)")
    prev_path = previous.path if previous is not None else None
    prev_goal = previous.q_goal if previous is not None else None
    tol = (cfg.keep_tolerance_m, cfg.keep_tolerance_deg)
    if previous is not None and (previous.arrived or _arriving(planner, q_s, tail, cfg)):
        tol = (cfg.arrival_tolerance_m, cfg.arrival_tolerance_deg)  # hysteresis at the goal
    if (
        prev_path is not None
        and tail_valid
        and _reaches(planner, tail.q[-1], goal.position, goal.rotation, *tol)
    ):
        esc = previous.escape_end if escaping else -1
        return done(tail, prev_path, prev_goal, "keep", esc=esc)

    def plan_from(q0: np.ndarray, v0: np.ndarray):
        """The planner's motion from ``q0`` moving at ``v0`` (``(result, failure)``)."""
        plan_scene = Scene(
            scene.scene_id, q0, goal.position, goal.rotation, obs,
            [f"{n}@{k}" for k in range(cfg.prediction_samples) for n in here.capsule_names],
        )  # fmt: skip
        try:
            from hatraj.planner.planner import WarmStart

            # the IK goal: on the previous goal's branch, else (follow.goal_choice: nearest)
            # the valid solution nearest the robot's configuration: the shortest motion
            near = prev_goal
            if near is None and cfg.goal_choice == "nearest":
                near = q0
            warm = None if near is None else WarmStart(q_goal_near=near)
            if prev_path is not None and prev_goal is not None and sampler != "rrtconnect":
                warm = WarmStart(
                    prior=shifted_plan(
                        prev_path, q0, prev_goal, len(prev_path), planner.gen_cfg.resample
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
                start_velocity=v0,
            )[0]
            return res, res.failure
        except SceneError as exc:  # the human is (predicted) at the robot's position
            return None, str(exc)

    if inside and not escaping:
        if not near_rest:  # moving into what it plans around: stop first, leave from rest
            return brake_here("inside the planned-around capsules while moving: braking")
        return _escape(planner, cfg, ex, commanded, i_s, obs, plan_from, done, brake_here)
    if escaping and tail_valid:  # on the way out: the rest of it, then a plan from its end
        end = previous.escape_end
        way = commanded.tail(i_s)
        way = Commanded(i_s, rate, way.q[: end - i_s + 1], way.qd[: end - i_s + 1],
                        way.qdd[: end - i_s + 1])  # fmt: skip
        used = deadline
        res, failure = plan_from(way.q[-1], np.zeros_like(q_s))
        out = _then(way, res, a_before, ex)
        if out is not None:
            return done(out, res.trajectory, res.q_goal, "escape", plan=res, esc=end)
        return done(tail, prev_path, prev_goal, "hold", failure, res, esc=end)
    used = deadline
    res, failure = plan_from(q_s, v_s)
    if res is not None and res.motion is not None:  # a timed call: a plan has its motion
        for cmd in _junctions(commanded, res.motion, i_s, cfg.blend_s):
            if within_limits(a_before, cmd, ex) and _valid(planner, cmd.q, obs):
                return done(cmd, res.trajectory, res.q_goal, "plan", plan=res)
        if not near_rest:  # no cross-fade: stop, then replan from rest
            return brake_here("no cross-fade into the new motion within the limits and valid", res)
        failure = "no motion from rest within the limits and valid"
    if tail_valid and prev_path is not None:
        esc = previous.escape_end if escaping else -1
        return done(tail, prev_path, prev_goal, "hold", failure, res, esc)
    return brake_here(failure, res)


def _escape(planner, cfg, ex, commanded, i_s, obs, plan_from, done, brake_here) -> Replan:
    """From rest inside what the robot plans around: the way out
    (:func:`hatraj.robot.escape.separation_escape`) timed from rest to rest, then the
    planner's motion from its end (``escape``; the way out alone when none is found: the
    next cycle plans from where it leads); at rest with a named reason when there is no
    way out."""
    col = planner.collision
    q_s = commanded.state(i_s)[0]
    rng = np.random.default_rng([planner.eval_cfg.seed, i_s])
    way = separation_escape(
        col, q_s, obs, cfg.escape_steps, planner.planner_cfg.escape_directions, rng,
        col.cfg.margin_slack, cfg.escape_segments,
    )  # fmt: skip
    if way is None or len(way) < 2:
        return brake_here(
            "at rest inside the planned-around capsules with no straight way out that opens "
            "up (follow.escape_steps, planner.escape_directions): waiting for the person"
        )
    # each straight move timed from rest to rest (a spline through the corners would leave
    # the lines that were checked to open up), the samples run back to back
    free = dataclasses.replace(ex, separation=False)
    parts = []
    for a, b in zip(way[:-1], way[1:]):
        motion, why = timed_motion(col, np.stack([a, b]), None, free, commanded.rate_hz)
        if motion is None or not opens_up(
            col, col.densify(motion.positions[None])[0], obs, col.cfg.margin_slack
        ):
            return brake_here(f"the way out of the planned-around capsules not timed ({why})")
        parts.append(motion)
    out = Commanded(
        i_s,
        commanded.rate_hz,
        np.concatenate([parts[0].positions] + [m.positions[1:] for m in parts[1:]]),
        np.concatenate([parts[0].velocities] + [m.velocities[1:] for m in parts[1:]]),
        np.concatenate([parts[0].accelerations] + [m.accelerations[1:] for m in parts[1:]]),
    )
    end = out.end
    res, failure = plan_from(way[-1], np.zeros_like(q_s))
    a_before = commanded.state(i_s - 1)[2] if i_s > commanded.i0 else None
    both = _then(out, res, a_before, ex)
    if both is not None:
        return done(both, res.trajectory, res.q_goal, "escape", plan=res, esc=end)
    return done(out, None, None, "escape", failure, esc=end)


def _then(way: Commanded, res, a_before, ex: ExecutionConfig) -> Commanded | None:
    """The way out ``way`` (ending at rest), then the planned motion of ``res`` from its end
    (None: no motion, or the two not within the limits)."""
    if res is None or res.motion is None:
        return None
    m = res.motion
    out = Commanded(
        way.i0,
        way.rate_hz,
        np.concatenate([way.q, m.positions[1:]]),
        np.concatenate([way.qd, m.velocities[1:]]),
        np.concatenate([way.qdd, m.accelerations[1:]]),
    )
    return out if within_limits(a_before, out, ex) else None
