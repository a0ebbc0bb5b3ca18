"""Closed-loop replanning: the executed motion against the human at the same instant."""

import json

import numpy as np
import pytest

from hatraj.cli import main
from hatraj.data.human_motion import GoalMotion, HumanMotion
from hatraj.data.scene import Scene, scene_to_dict
from hatraj.evaluation.follow import follow_scene, follow_summary
from hatraj.planner.planner import Planner
from hatraj.robot.kinematics import forward_kinematics

UP = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
FAR = np.array([2.0, 2.0, 0.0, 2.0, 2.0, 0.3, 0.06])


@pytest.fixture(scope="module")
def planner(ckpts):
    d, p = ckpts
    return Planner.load(d / "consistency-jerk.ckpt", device="cpu", params=p)


def _scene(collision, caps_t, caps, sid="into-path"):
    q_goal = UP + np.array([0.9, 0.3, -0.5, 0.2, 0.3, 0.1])
    fk = forward_kinematics(collision.chain, q_goal)
    human = HumanMotion(np.asarray(caps_t, float), np.asarray(caps, float), ("forearm",))
    goal = GoalMotion(np.zeros(1), fk.ee_pos[None], fk.ee_rot[None])
    return Scene(sid, UP.copy(), fk.ee_pos, fk.ee_rot, human.at(0.0), ["forearm"], human, goal)


@pytest.mark.slow
def test_the_hand_moving_into_the_path_hits_plan_once_not_replanning(planner, collision):
    import dataclasses

    # the scenario is built on the most manipulable goal's path (on the nearest goal's the
    # forearm's approach sweeps over the wrist at the first switch: the start is refused and
    # the robot brakes where the forearm comes to rest)
    cfg = dataclasses.replace(planner.params.follow, goal_choice="manipulability")
    # where the blind plan's robot will be: its tool 85 % into the executed motion
    static = _scene(collision, [0.0], [[FAR]])
    blind = follow_scene(planner, static, "plan_once", cfg)
    q = np.asarray(blind["executed"]["positions"])
    t = np.asarray(blind["executed"]["time_from_start"])
    moving = np.nonzero(np.abs(np.diff(q, axis=0)).max(1) > 0)[0]
    k = int(moving[0] + 0.85 * (moving[-1] - moving[0]))
    tool = forward_kinematics(collision.chain, q[k]).ee_pos
    # a forearm sliding in from outside onto that point early, then staying there
    out = np.array([*tool[:2], 0.0]) / np.linalg.norm(tool[:2])
    here = np.array([*tool - [0, 0, 0.05], *tool + [0, 0, 0.05], 0.05])
    away = here + np.concatenate([out, out, [0.0]])
    t_arrive = float(t[moving[0]] + 0.35 * (t[moving[-1]] - t[moving[0]]))
    scene = _scene(collision, [0.0, 0.1, t_arrive], [[away], [away], [here]])
    once = follow_scene(planner, scene, "plan_once", cfg)
    assert once["contacts"] > 0  # executed blindly, the old plan runs into the arm
    closed = follow_scene(planner, scene, "replan", cfg)
    assert closed["contacts"] == 0 and closed["min_separation_m"] > 0.0
    assert len(closed["replans"]) > 5
    assert any(r["t"] >= t_arrive for r in closed["replans"])
    s = follow_summary([closed])
    assert s["collisions"] == 0 and s["replan_ms_p50"] > 0


def test_follow_writes_one_line_per_scene_and_static_scenes_plan_as_before(
    planner, collision, ckpts, tmp_path
):
    import yaml

    d, p = ckpts
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump(p))
    scene = _scene(collision, [0.0], [[FAR]], sid="static")
    path = tmp_path / "s.jsonl"
    path.write_text(json.dumps(scene_to_dict(scene)) + "\n")
    out = tmp_path / "follow.jsonl"
    argv = ["follow", str(path), "--out", str(out), "--method", "plan_once"]
    argv += ["--checkpoint", str(d / "consistency-jerk.ckpt"), "--params", str(params)]
    code = main(argv)
    assert code in (0, 1)
    row = json.loads(out.read_text().splitlines()[0])
    assert set(row) >= {"scene_id", "success", "executed", "replans", "warnings"}
    ex = row["executed"]
    assert len(ex["time_from_start"]) == len(ex["positions"]) and len(ex["positions"][0]) == 6
    np.testing.assert_allclose(np.diff(ex["time_from_start"]), 1.0 / 125.0)
    assert row["replans"][0].keys() >= {"t", "ms", "kept_previous"}
    # a k = 1 scene is the static scene: the same plan with the same seed
    flat = Scene("static", scene.q_start, scene.goal_position, scene.goal_rotation,
                 scene.capsules, ["forearm"])  # fmt: skip
    a = planner.plan(scene, seed=3, deadline_ms=0.0)
    b = planner.plan(flat, seed=3, deadline_ms=0.0)
    assert a.success_strict == b.success_strict
    if a.trajectory is not None:
        np.testing.assert_array_equal(a.trajectory, b.trajectory)


def test_a_monitored_cell_hands_over_sooner_within_the_limits(planner, collision, params):
    from hatraj.core.config import MonitorConfig, from_params

    mcfg = from_params(MonitorConfig, params["monitor"], "monitor")
    q_goal = UP + np.array([0.9, 0.3, -0.5, 0.2, 0.3, 0.1])
    tool = forward_kinematics(collision.chain, q_goal).ee_pos
    out = np.array([*tool[:2], 0.0]) / np.linalg.norm(tool[:2])
    hand = tool + 0.2 * out  # a forearm held still 20 cm beyond the goal
    arm = np.array([*hand, *(hand + 0.25 * out), 0.04])
    scene = _scene(collision, [0.0], [[arm]], sid="handover")
    bound = follow_scene(planner, scene, "replan")
    mon = follow_scene(planner, scene, "replan", monitor=mcfg)
    assert mon["success"] and mon["contacts"] == 0 and mon["monitored"]
    rate = planner.exec_cfg.rate_hz

    def moving_s(row):
        v = np.abs(np.asarray(row["executed"]["velocities"])).max(1)
        idx = np.nonzero(v > 1e-3)[0]
        return (idx[-1] - idx[0]) / rate

    assert moving_s(mon) < moving_s(bound)
    q = np.asarray(mon["executed"]["positions"])
    ex = planner.exec_cfg
    v = np.diff(q, axis=0) * rate
    a = np.diff(v, axis=0) * rate
    assert np.all(np.abs(v) <= np.asarray(ex.velocity_limits) * 1.001)
    assert np.all(np.abs(a) <= np.asarray(ex.acceleration_limits) * 1.05)
    m = mon["monitor"]
    assert len(m["override"]) == len(q) and 0.0 <= min(m["override"]) <= 1.0
    sep = np.array([np.inf if d is None else d for d in m["separation"]])
    moving = np.abs(np.asarray(mon["executed"]["velocities"])).max(1) > 1e-6
    assert np.all((sep - np.asarray(m["protective"]))[moving] >= -1e-3)
    # the record names each tick's speeds toward each other, override rate and stop
    for key in ("v_human", "v_robot", "override_rate", "stop"):
        assert len(m[key]) == len(q)
    assert max(m["v_human"]) <= 1e-9 + 0.05  # a forearm held still: no approach measured
    np.testing.assert_allclose(np.diff(m["override"]) * rate, np.asarray(m["override_rate"])[1:],
                               atol=1e-6)  # fmt: skip


@pytest.mark.slow
def test_a_monitored_cell_plans_a_goal_the_grown_person_leaves_no_ik_solution_for(
    planner, collision, params
):
    """A still forearm 22 mm (meshes) from the robot at its goal: around the person grown
    by ``monitor.plan_margin`` (15 mm) the goal has no valid IK solution (10 mm clearance);
    the cell then plans around the person as seen, and the monitor keeps C + Z (20 mm)."""
    from hatraj.core.config import MonitorConfig, from_params

    mcfg = from_params(MonitorConfig, params["monitor"], "monitor")
    q_goal = UP + np.array([0.9, 0.3, -0.5, 0.2, 0.3, 0.1])
    tool = forward_kinematics(collision.chain, q_goal).ee_pos
    out = np.array([*tool[:2], 0.0]) / np.linalg.norm(tool[:2])
    gap = 0.15
    for _ in range(4):  # the forearm moved along ``out`` until the meshes are 22 mm apart
        hand = tool + gap * out
        arm = np.array([[*hand, *(hand + 0.25 * out), 0.04]])
        d = collision.exact.pair_distances(q_goal[None], arm)
        gap -= min(float(v[0]) for k, v in d.items() if "|obstacle" in k) - 0.022
    scene = _scene(collision, [0.0], [arm], sid="close-handover")
    grown = scene.grown(mcfg.plan_margin)
    assert planner.solve_goal_result(grown, 0).success is False
    assert planner.solve_goal_result(scene, 0).success
    mon = follow_scene(planner, scene, "replan", monitor=mcfg)
    assert mon["success"] and mon["contacts"] == 0, mon["warnings"]
    assert any("plan_margin" in w for w in mon["warnings"])
    ex = planner.exec_cfg
    assert mon["min_separation_m"] >= ex.intrusion + ex.uncertainty - 1e-3  # C + Z


def _forearm_beside(collision, q, gap: float) -> np.ndarray:
    """A still forearm ``[7]`` beside the tool of ``q``, ``gap`` m from the robot's capsules
    (negative: that deep in contact)."""
    tool = forward_kinematics(collision.chain, q).ee_pos
    out = np.array([*tool[:2], 0.0]) / np.linalg.norm(tool[:2])
    arm = np.array([*(tool + 0.3 * out - [0, 0, 0.15]), *(tool + 0.3 * out + [0, 0, 0.15]), 0.0])
    arm[6] = collision.fast.distances(q[None], arm[None], 10.0)[0].min() - gap
    return arm


def _first_motion_s(row) -> float:
    v = np.abs(np.asarray(row["executed"]["velocities"])).max(1)
    idx = np.nonzero(v > 1e-3)[0]
    return float(idx[0]) / 125.0 if len(idx) else np.inf


@pytest.mark.slow
def test_a_robot_at_rest_inside_the_planning_margin_moves_within_half_a_second(
    planner, collision, params
):
    from hatraj.core.config import MonitorConfig, from_params

    mcfg = from_params(MonitorConfig, params["monitor"], "monitor")
    for gap in (0.005, 0.010, 0.015):  # all inside the grown person's clearance (25 mm)
        arm = _forearm_beside(collision, UP, gap)
        scene = _scene(collision, [0.0], [[arm]], sid=f"margin-{gap}")
        row = follow_scene(planner, scene, "replan", monitor=mcfg)
        assert _first_motion_s(row) <= 0.5, (gap, row["warnings"][:3])
        assert row["contacts"] == 0 and row["success"], (gap, row["warnings"][:3])
        assert not any("'q_start' is in collision" in w for w in row["warnings"])


@pytest.mark.slow
@pytest.mark.parametrize(
    ("q_rest", "within_s"),
    [
        (UP + np.array([0.3, 0.4, -0.6, 0.2, 0.5, 0.1]), 0.5),
        # the upright home pose is an elbow singularity: beside its tool a vertical forearm
        # can be left only to second order, so the way out starts slower
        (UP, 0.75),
    ],
    ids=["generic", "upright"],
)
def test_a_hand_moving_into_the_robot_at_rest_is_yielded_to(
    planner, collision, params, q_rest, within_s
):
    from hatraj.core.config import MonitorConfig, from_params

    mcfg = from_params(MonitorConfig, params["monitor"], "monitor")
    far = _forearm_beside(collision, q_rest, 0.3)
    into = _forearm_beside(collision, q_rest, -0.01)  # 1 cm into the robot's capsules
    # the robot rests at its goal; the forearm comes into it by t = 1 s and stays there
    fk = forward_kinematics(collision.chain, q_rest)
    human = HumanMotion(np.array([0.0, 0.5, 1.0]), np.stack([[far], [far], [into]]),
                        ("forearm",))  # fmt: skip
    goal = GoalMotion(np.zeros(1), fk.ee_pos[None], fk.ee_rot[None])
    scene = Scene("pushed", q_rest.copy(), fk.ee_pos, fk.ee_rot, far[None].copy(),
                  ["forearm"], human, goal)  # fmt: skip
    row = follow_scene(planner, scene, "replan", monitor=mcfg)
    t = np.asarray(row["executed"]["time_from_start"])
    q = np.asarray(row["executed"]["positions"])
    after = np.nonzero(t >= 1.0)[0]
    d = np.array([collision.fast.distances(q[i : i + 1], into[None], 10.0)[0].min()
                  for i in after])  # fmt: skip
    assert d[0] < 0.0  # the person moved into the robot
    # it moves out within 0.5 s (the capsules bound the meshes from below) and stays out
    out = np.nonzero(d > 0.0)[0]
    assert len(out) and t[after[out[0]]] - 1.0 <= within_s
    assert np.all(d[out[0] :] > 0.0)


@pytest.mark.slow
def test_a_withdrawn_hand_is_not_chased_into_the_body(planner, collision, params):
    from hatraj.core.config import MonitorConfig, check_params, from_params
    from hatraj.data.motion_families import draw_motion_scenes

    p = check_params(params)
    mcfg = from_params(MonitorConfig, params["monitor"], "monitor")
    (scene,) = draw_motion_scenes(collision, p.scene, p.moving, p.motions, "withdraw", 1, seed=21)
    for monitor in (mcfg, None):
        row = follow_scene(planner, scene, "replan", monitor=monitor)
        assert row["contacts"] == 0 and row["at_rest"]


def test_a_jittering_tracked_goal_lets_the_robot_come_to_rest(planner, collision):
    q_goal = UP + np.array([0.9, 0.3, -0.5, 0.2, 0.3, 0.1])
    fk = forward_kinematics(collision.chain, q_goal)
    rng = np.random.default_rng(4)
    t = np.arange(0.0, 4.0, 1.0 / 30.0)  # a tracked hand's goal, 30 frames a second
    jitter = rng.normal(scale=0.005, size=(len(t), 3))  # 5 mm per axis: well inside 5 cm
    goal = GoalMotion(t, fk.ee_pos + jitter, np.repeat(fk.ee_rot[None], len(t), 0))
    human = HumanMotion(t, np.repeat(FAR[None, None], len(t), 0), ("forearm",))
    scene = Scene("jitter", UP.copy(), fk.ee_pos, fk.ee_rot, FAR[None].copy(), ["forearm"],
                  human, goal)  # fmt: skip
    row = follow_scene(planner, scene, "replan")
    assert row["success"] and row["at_rest"]
    v = np.abs(np.asarray(row["executed"]["velocities"])).max(1)
    rest = np.nonzero(v > 1e-3)[0][-1] / 125.0  # it came to rest here
    assert rest < scene.end_time  # before the jitter ended: the hysteresis kept it at rest
    late = [r for r in row["replans"] if r["t"] > rest + 0.2]
    assert late and all(r["action"] == "keep" for r in late)
