"""OMPL behind one function: plan a joint-space path with RRT, RRT* or RRTConnect.

Edges are validated by :class:`DenseMotionValidator`, an ``ob.MotionValidator`` that checks
the straight joint-space segment with the project's collision model at
``collision.resolution`` rad per joint (the same dense check the dataset and the evaluation
use), instead of OMPL's extent-fraction resolution. Budgets are iteration counts (a
``PlannerTerminationCondition`` that counts its calls), never wall time, so a seeded run is
reproducible. OMPL's global seed is set before any space or planner exists: :func:`seed_ompl`
(once per process), or :func:`reseed_ompl` (a generated shard, in a reused process).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from hatraj.robot.collision import CollisionModel
from hatraj.robot.ur5 import DOF

__all__ = [
    "PLANNERS",
    "DenseMotionValidator",
    "PlanOutcome",
    "plan_path",
    "reseed_ompl",
    "seed_ompl",
]

PLANNERS = {"rrt": og.RRT, "rrtstar": og.RRTstar, "rrtconnect": og.RRTConnect}
_SEEDED: list[int] = []


def seed_ompl(seed: int, strict: bool = True) -> None:
    """Seed OMPL's global RNG (once per process, before any OMPL object is created);
    ``strict=False``: keep an earlier seed of this process instead of refusing (a planner's
    fallback inside a process that already planned with OMPL)."""
    if _SEEDED and _SEEDED[0] != seed and not strict:
        return
    if _SEEDED and _SEEDED[0] != seed:
        raise RuntimeError(
            f"OMPL was already seeded with {_SEEDED[0]} in this process; objects made since "
            "keep that stream (reseed_ompl resets the generator for the objects made next)"
        )
    if not _SEEDED:
        ou.setLogLevel(ou.LogLevel.LOG_ERROR)
        ou.RNG.setSeed(int(seed) % (2**31 - 1) + 1)  # OMPL needs a positive seed
        _SEEDED.append(seed)


def reseed_ompl(seed: int) -> None:
    """Reset OMPL's global seed generator to ``seed``, in a process that may have planned.

    OMPL hands every new RNG (each space's sampler, each planner) the next seed of one global
    generator; resetting it makes the OMPL objects created afterwards draw exactly what they
    would in a fresh process seeded with ``seed`` (the default dataset's 80 shards from reused
    workers equal those from one fresh process per shard, but for the wall-clock
    ``plan_time_s``). Objects created before keep their streams, so call this before creating
    any of the next unit of work's spaces or planners. OMPL's "changing seed now" error
    message is silenced for the call; OMPL then logs errors only (as after
    :func:`seed_ompl`)."""
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    try:
        ou.RNG.setSeed(int(seed) % (2**31 - 1) + 1)  # OMPL needs a positive seed
    finally:
        ou.setLogLevel(ou.LogLevel.LOG_ERROR)
    _SEEDED[:] = [seed]


def _to_np(state) -> np.ndarray:
    return np.array([state[i] for i in range(DOF)])


class DenseMotionValidator(ob.MotionValidator):
    """Straight joint-space edges checked at ``collision.resolution`` by the collision model."""

    def __init__(self, si, collision: CollisionModel, obstacles: np.ndarray) -> None:
        super().__init__(si)  # si is not stored on self (nanobind leak warnings at exit)
        self.collision = collision
        self.obstacles = obstacles

    def checkMotion(self, s1, s2, *last_valid) -> bool:
        return self.collision.is_segment_valid(_to_np(s1), _to_np(s2), self.obstacles)


@dataclasses.dataclass
class PlanOutcome:
    """``path [K, 6]`` (rad) from start to goal, or None with ``reason`` set."""

    path: np.ndarray | None
    reason: str  # "ok", "start_invalid", "goal_invalid", "no_solution"
    plan_time_s: float
    iterations: int


def _fill(space, q: np.ndarray):
    s = space.allocState()
    for i in range(DOF):
        s[i] = float(q[i])
    return s


def plan_path(
    collision: CollisionModel,
    obstacles: np.ndarray,
    q_start: np.ndarray,
    q_goal: np.ndarray,
    planner: str,
    max_iterations: int,
    range_: float,
    goal_bias: float,
    shortcut: bool,
    smooth_bspline: bool,
    stop_at_first: bool,
    time_limit_s: float | None = None,
    box: tuple[np.ndarray, np.ndarray] | None = None,
) -> PlanOutcome:
    """Plan from ``q_start [6]`` to ``q_goal [6]`` among ``obstacles [N, 7]``; either may be
    a set ``[S, 6]`` (several starts in the start tree, an ``ob.GoalStates`` goal: the path
    joins one of each, bit-exact; the invalid members dropped).

    ``planner``: "rrt", "rrtstar" or "rrtconnect"; ``max_iterations``: planner-loop budget;
    ``range_``: extension length (rad, Euclidean), 0 = OMPL's default; ``stop_at_first``:
    return at the first exact solution (RRT* otherwise spends its whole budget improving it);
    ``time_limit_s``: the planner loop also stops after this many seconds of the call (a
    deadline; not reproducible, unlike the iteration budget); ``box``: ``(lower [6], upper
    [6])`` rad, the joint box searched (the joint limits by default; a smaller one keeps the
    path inside it, as the dataset's planner does).
    Optional OMPL post-processing: ``shortcut`` (PathSimplifier.reduceVertices) and
    ``smooth_bspline``; both only accept changes their motion checks validate.
    """
    if planner not in PLANNERS:
        raise ValueError(f"planner must be one of {sorted(PLANNERS)}, got {planner!r}")
    t0 = time.perf_counter()
    starts = np.asarray(q_start, dtype=float).reshape(-1, DOF)
    goals = np.asarray(q_goal, dtype=float).reshape(-1, DOF)
    starts = starts[np.atleast_1d(collision.is_valid(starts, obstacles))]
    if not len(starts):
        return PlanOutcome(None, "start_invalid", 0.0, 0)
    goals = goals[np.atleast_1d(collision.is_valid(goals, obstacles))]
    if not len(goals):
        return PlanOutcome(None, "goal_invalid", 0.0, 0)

    space = ob.RealVectorStateSpace(DOF)
    bounds = ob.RealVectorBounds(DOF)
    lo, hi = (collision.lower, collision.upper) if box is None else box
    for i in range(DOF):
        bounds.setLow(i, float(lo[i]))
        bounds.setHigh(i, float(hi[i]))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(lambda s: bool(collision.is_valid(_to_np(s), obstacles)))
    validator = DenseMotionValidator(si, collision, obstacles)
    si.setMotionValidator(validator)
    si.setup()
    pdef = ob.ProblemDefinition(si)
    if len(starts) == 1 and len(goals) == 1:
        pdef.setStartAndGoalStates(_fill(space, starts[0]), _fill(space, goals[0]))
    else:
        for q in starts:
            pdef.addStartState(_fill(space, q))
        goal_set = ob.GoalStates(si)
        for q in goals:
            goal_set.addState(_fill(space, q))
        pdef.setGoal(goal_set)
    pl = PLANNERS[planner](si)
    if range_ > 0:
        pl.setRange(range_)
    if hasattr(pl, "setGoalBias"):
        pl.setGoalBias(goal_bias)
    pl.setProblemDefinition(pdef)
    pl.setup()
    count = [0]

    def done() -> bool:
        count[0] += 1
        if stop_at_first and pdef.hasExactSolution():
            return True
        if time_limit_s is not None and time.perf_counter() - t0 > time_limit_s:
            return True
        return count[0] > max_iterations

    pl.solve(ob.PlannerTerminationCondition(done))
    if not pdef.hasExactSolution():
        return PlanOutcome(None, "no_solution", time.perf_counter() - t0, count[0])
    path = pdef.getSolutionPath()
    if shortcut or smooth_bspline:
        simplifier = og.PathSimplifier(si)
        if shortcut:
            simplifier.reduceVertices(path)
        if smooth_bspline:
            simplifier.smoothBSpline(path)
    states = np.array([_to_np(s) for s in path.getStates()])
    # OMPL keeps the start and goal states; make them bit-exact (the nearest of each set)
    states[0] = starts[np.argmin(np.abs(starts - states[0]).max(1))]
    states[-1] = goals[np.argmin(np.abs(goals - states[-1]).max(1))]
    return PlanOutcome(states, "ok", time.perf_counter() - t0, count[0])
