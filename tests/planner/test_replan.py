"""One replanning cycle's parts: what the replan predicts of the human, the warm start."""

import numpy as np
import pytest

from hatraj.data.human_motion import HumanMotion
from hatraj.data.scene import Scene
from hatraj.planner.replan import predicted_capsules, shifted_plan

FAR_CAPS = np.array([[2.0, 2.0, 0.0, 2.0, 2.0, 0.3, 0.06]])


def _scene(t, caps):
    hm = HumanMotion(np.asarray(t, float), np.asarray(caps, float), ("forearm",))
    return Scene("s", np.zeros(6), np.zeros(3), np.eye(3), hm.at(0.0), ["forearm"], hm)


def test_prediction_sweeps_the_observed_velocity_without_the_future():
    a = [0.5, 0.0, 0.2, 0.5, 0.0, 0.5, 0.05]
    b = [0.3, 0.0, 0.2, 0.3, 0.0, 0.5, 0.05]  # moves -0.2 m in x over 1 s
    s = _scene([0.0, 1.0, 2.0], [[a], [b], [a]])  # ... and back: not visible at t = 0.5
    sweep = predicted_capsules(s, 0.5, 0.2, 3, 0.1)
    assert sweep.shape == (3, 7)
    np.testing.assert_allclose(sweep[:, 0], [0.4, 0.38, 0.36])
    np.testing.assert_allclose(sweep[:, 6], 0.05)
    # at rest: copies of the capsules where they are
    still = predicted_capsules(s, 3.0, 0.2, 3, 0.1)
    np.testing.assert_allclose(still, np.repeat(np.asarray([a]), 3, 0))


def test_shifted_plan_starts_here_and_ends_on_the_new_goal():
    path = np.linspace(0.0, 1.0, 20)[:, None] * np.ones(6)
    q_now = path[7] + 0.01
    goal = np.full(6, 1.2)
    out = shifted_plan(path, q_now, goal, 20, "uniform")
    assert out.shape == (20, 6)
    np.testing.assert_array_equal(out[0], q_now)
    np.testing.assert_array_equal(out[-1], goal)
    assert np.all(np.diff(out[:, 0]) > 0)  # still going the same way


def test_a_robot_at_rest_without_a_plan_searches_longer_each_cycle(ckpts, monkeypatch):
    """Braked and waiting, each cycle that finds no plan doubles the next one's deadline up
    to follow.rest_deadline_ms; a moving robot keeps follow.deadline_ms; a plan resets."""
    import dataclasses

    from hatraj.execution.junction import Commanded
    from hatraj.planner.planner import Planner
    from hatraj.planner.replan import replan

    d, p = ckpts
    planner = Planner.load(d / "consistency-jerk.ckpt", device="cpu", params=p)
    cfg = dataclasses.replace(planner.params.follow, deadline_ms=10.0, rest_deadline_ms=35.0)
    # a goal no IK solution reaches: every replan fails
    scene = Scene("far", np.zeros(6), np.array([3.0, 0.0, 0.5]), np.eye(3), FAR_CAPS, ["arm"])
    rest = Commanded.at_rest(np.array([0.0, -1.2, 1.0, -1.4, -1.5, 0.0]), 0, 125.0)
    prev, used = None, []
    for k in range(4):
        r = replan(planner, scene, 0.1 * k, rest if prev is None else prev.commanded, prev, cfg)
        assert r.action == "brake" and r.misses == k + 1
        used.append(r.deadline_ms)
        prev = r
    assert used == [10.0, 20.0, 35.0, 35.0]
    # the same misses while moving: no growth
    q = np.repeat(rest.q, 400, axis=0)
    moving = Commanded(0, 125.0, q, np.full_like(q, 0.1), np.zeros_like(q))
    r = replan(planner, scene, 0.5, moving, prev, cfg)
    assert r.deadline_ms == 10.0


def test_a_robot_at_rest_runs_a_new_motion_without_a_cross_fade(params):
    """A cross-fade from rest into a motion timed near the acceleration limit exceeds it;
    at rest where the motion starts, the motion itself is the first junction tried."""
    from hatraj.core.config import check_params
    from hatraj.execution.junction import Commanded, within_limits
    from hatraj.execution.time_law import time_law
    from hatraj.planner.replan import _junctions

    ex = check_params(params).execution
    up = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
    m = time_law(np.linspace(up, up + 1.0, 32), ex)
    rest = Commanded.at_rest(up, 10, m.rate_hz)
    first, *fades = list(_junctions(rest, m, 10, (0.1, 0.2)))
    np.testing.assert_array_equal(first.q, m.positions)
    assert first.i0 == 10 and within_limits(None, first, ex) and len(fades) == 2
    moving = Commanded.from_motion(m, 0)  # mid-motion: only the cross-fades
    assert len(list(_junctions(moving, m, 20, (0.1, 0.2)))) == 2


def test_a_replan_whose_motion_the_time_law_rejects_plans_the_next_candidate(
    ckpts, collision, time_law_refusing_first
):
    """A replan times its candidates inside the planner's call, from the switch state: the
    time law refusing the first one (constructed) sends the call to the next candidate or
    the fallback, and the cycle still plans (it used to brake)."""
    import dataclasses

    from hatraj.execution.junction import Commanded
    from hatraj.planner.planner import Planner
    from hatraj.planner.replan import replan
    from hatraj.robot.kinematics import forward_kinematics

    d, p = ckpts
    planner = Planner.load(d / "consistency-jerk.ckpt", device="cpu", params=p)
    cfg = dataclasses.replace(planner.params.follow, deadline_ms=1000.0)  # time to go on
    q0 = np.array([0.0, -1.2, 1.0, -1.4, -1.5, 0.0])
    fk = forward_kinematics(collision.chain, q0 + np.array([0.6, 0.2, -0.3, 0.1, 0.2, 0.1]))
    scene = Scene("rejected", q0, fk.ee_pos, fk.ee_rot, FAR_CAPS, ["arm"])
    rest = Commanded.at_rest(q0, 0, planner.exec_cfg.rate_hz)
    seen = time_law_refusing_first
    r = replan(planner, scene, 0.0, rest, None, cfg)
    assert r.action == "plan", r.failure
    assert len(seen) >= 2 and not np.array_equal(r.path, seen[0])
    np.testing.assert_array_equal(r.commanded.q[0], q0)


def test_a_first_replan_aims_at_the_ik_solution_nearest_the_robot(ckpts, collision):
    """follow.goal_choice: nearest takes, of the goal's valid IK solutions (each joint turned
    the shorter way round), the one nearest the robot; manipulability the most manipulable
    (the same call otherwise). A start beyond a full turn of the base: only a turned
    solution is near it."""
    import dataclasses

    from hatraj.execution.junction import Commanded
    from hatraj.planner.planner import Planner
    from hatraj.planner.replan import replan
    from hatraj.robot.kinematics import forward_kinematics, nearest_turn

    d, p = ckpts
    planner = Planner.load(d / "consistency-jerk.ckpt", device="cpu", params=p)
    q_goal = np.array([0.3, -1.3, 1.2, -1.5, -1.4, 0.2])
    q0 = q_goal + np.array([2 * np.pi - 0.5, 0.1, -0.2, 0.1, 0.1, 0.0])
    fk = forward_kinematics(collision.chain, q_goal)
    scene = Scene("turned", q0, fk.ee_pos, fk.ee_rot, FAR_CAPS, ["arm"])
    rest = Commanded.at_rest(q0, 0, planner.exec_cfg.rate_hz)
    goals = {}
    for choice in ("nearest", "manipulability"):
        cfg = dataclasses.replace(planner.params.follow, goal_choice=choice, deadline_ms=500.0)
        r = replan(planner, scene, 0.0, rest, None, cfg)
        assert r.q_goal is not None, r.failure
        goals[choice] = r.q_goal
    ik = planner.solve_goal_result(scene, planner.eval_cfg.seed)
    lo, hi = collision.lower, collision.upper
    turned = np.stack([nearest_turn(q, q0, lo, hi) for q in ik.solutions])
    best = np.abs(turned - q0).max(axis=1).min()
    assert np.abs(goals["nearest"] - q0).max() == pytest.approx(best, abs=1e-6)
    assert np.abs(goals["manipulability"] - q0).max() > best + 1.0
