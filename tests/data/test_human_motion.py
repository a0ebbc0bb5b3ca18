"""Moving scenes: keyframe interpolation, the static case, the JSON format and its errors,
and the drawn reaches (minimum-jerk hand path, a start valid at every keyframe)."""

import json
import math
import re

import numpy as np
import pytest

from hatraj.cli import main
from hatraj.data.human_motion import exp3
from hatraj.data.moving import draw_moving_scenes, minimum_jerk
from hatraj.data.scene import SceneError, scene_from_dict, scene_to_dict
from hatraj.robot.kinematics import rotation_angle

CAP = {"name": "forearm", "radius": 0.05}


def _moving(k_times=(0.0, 1.0), moved=0.2):
    caps = [[{**CAP, "p1": [0.6, 0.0, 0.2], "p2": [0.6 - moved * i, 0.0, 0.5]}] for i in
            range(len(k_times))]  # fmt: skip
    rot1 = exp3(np.array([0.0, 0.0, math.pi / 2]))
    return {
        "scene_id": "m",
        "q_start": [0.0, -1.57, 0.0, -1.57, 0.0, 0.0],
        "human_motion": {"t": list(k_times), "capsules": caps},
        "goal_motion": {
            "t": list(k_times),
            "position": [[0.4, 0.1 * i, 0.4] for i in range(len(k_times))],
            "rotation": [np.eye(3).tolist()] + [rot1.tolist()] * (len(k_times) - 1),
        },
    }


def test_capsules_and_goal_are_interpolated_between_keyframes_and_held_outside():
    s = scene_from_dict(_moving())
    assert s.moving and s.end_time == 1.0
    mid = s.at(0.25)
    np.testing.assert_allclose(mid.capsules[0, 3:6], [0.6 - 0.05, 0.0, 0.5])
    np.testing.assert_allclose(mid.goal_position, [0.4, 0.025, 0.4])
    # slerp: a quarter of the 90 deg turn, still a rotation
    assert math.degrees(float(rotation_angle(mid.goal_rotation, np.eye(3)))) == pytest.approx(22.5)
    np.testing.assert_allclose(mid.goal_rotation.T @ mid.goal_rotation, np.eye(3), atol=1e-12)
    np.testing.assert_array_equal(s.at(-1.0).capsules, s.at(0.0).capsules)
    np.testing.assert_array_equal(s.at(5.0).capsules, s.at(1.0).capsules)
    assert s.at(0.3).human_motion is None  # a static snapshot


def test_one_keyframe_is_the_static_scene():
    d = _moving(k_times=(0.0,))
    s = scene_from_dict(d)
    static = scene_from_dict(
        {
            "scene_id": "m",
            "q_start": d["q_start"],
            "goal_position": d["goal_motion"]["position"][0],
            "goal_rotation": d["goal_motion"]["rotation"][0],
            "capsules": d["human_motion"]["capsules"][0],
        }
    )
    for t in (0.0, 0.7, 9.0):
        at = s.at(t)
        np.testing.assert_array_equal(at.capsules, static.capsules)
        np.testing.assert_array_equal(at.goal_position, static.goal_position)
        np.testing.assert_array_equal(at.goal_rotation, static.goal_rotation)


def test_json_round_trip_keeps_the_motion():
    s = scene_from_dict(_moving(k_times=(0.0, 0.5, 1.2)))
    back = scene_from_dict(json.loads(json.dumps(scene_to_dict(s))))
    for t in (0.1, 0.6, 1.0):
        np.testing.assert_allclose(back.at(t).capsules, s.at(t).capsules)
        np.testing.assert_allclose(back.at(t).goal_rotation, s.at(t).goal_rotation)


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda d: d["human_motion"].update(t=[0.0, 0.0]), "strictly increasing"),
        (lambda d: d["human_motion"].update(t=[0.0, float("nan")]), "NaN"),
        (
            lambda d: d["human_motion"]["capsules"][1].append(
                {**CAP, "p1": [0] * 3, "p2": [1] * 3}
            ),
            "same capsules",
        ),
        (lambda d: d["human_motion"]["capsules"][1][0].update(name="hand"), "same capsules"),
        (lambda d: d["human_motion"]["capsules"].pop(), "keyframes"),
        (lambda d: d["goal_motion"]["position"].pop(), "position"),
        (lambda d: d["goal_motion"]["rotation"][1][0].__setitem__(0, 2.0), "rotation[1]"),
        (lambda d: d.update(capsules=[{**CAP, "p1": [9] * 3, "p2": [9] * 3}]), "capsules"),
    ],
)
def test_bad_moving_scenes_exit_2_naming_the_field(edit, field, tmp_path, capsys):
    d = _moving()
    edit(d)
    with pytest.raises(SceneError, match=re.escape(field)):
        scene_from_dict(d)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(d))
    assert main(["follow", str(path), "--out", str(tmp_path / "o.jsonl")]) == 2
    assert field in capsys.readouterr().err


def test_minimum_jerk_profile():
    s = minimum_jerk(np.linspace(0, 1, 101))
    assert s[0] == 0.0 and s[-1] == 1.0 and np.all(np.diff(s) >= 0)
    v = np.gradient(s, 0.01)
    assert abs(v[0]) < 1e-3 and abs(v[-1]) < 1e-3 and v.max() == pytest.approx(1.875, abs=1e-3)


def test_drawn_reaches_follow_a_straight_min_jerk_hand_path(collision, params):
    from hatraj.core.config import check_params

    p = check_params(params)
    scenes = draw_moving_scenes(collision, p.scene, p.moving, 3, seed=11)
    for s in scenes:
        hm = s.human_motion
        hands = hm.capsules[:, 2, 3:6]  # the forearm's far end
        start, end = hands[0], hands[-1]
        line = (hands - start) @ (end - start) / np.sum((end - start) ** 2)
        off = np.linalg.norm(start + line[:, None] * (end - start) - hands, axis=1)
        assert off.max() <= p.moving.arm_fit_tol + 1e-9  # on the straight line
        speed = np.linalg.norm(np.diff(hands, axis=0), axis=1) / np.diff(hm.t)
        hi = p.moving.peak_hand_speed[1]
        assert speed.max() <= hi * 1.001  # keyframes sample the bell-shaped speed profile
        np.testing.assert_allclose(hm.capsules[:, 0], hm.capsules[:1, 0].repeat(len(hm.t), 0))
        # the robot standing still at its start is never touched by the human
        assert collision.is_valid(s.q_start, hm.capsules.reshape(-1, 7))
        # the goal rides on the hand
        np.testing.assert_allclose(
            np.linalg.norm(s.goal_motion.position - hands, axis=1), p.scene.goal_offset
        )
