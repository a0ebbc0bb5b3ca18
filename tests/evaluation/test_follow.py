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
    # where the blind plan's robot will be: its tool 85 % into the executed motion
    static = _scene(collision, [0.0], [[FAR]])
    blind = follow_scene(planner, static, "plan_once")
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
    once = follow_scene(planner, scene, "plan_once")
    assert once["contacts"] > 0  # executed blindly, the old plan runs into the arm
    closed = follow_scene(planner, scene, "replan")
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
