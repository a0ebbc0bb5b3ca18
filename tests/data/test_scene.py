import json

import numpy as np
import pytest

from hatraj.data.scene import (
    SceneError,
    goal_pose9,
    load_scenes,
    sample_human,
    scene_from_dict,
    scene_to_dict,
)


def test_sampled_humans_follow_the_distribution(scene_cfg, rng):
    for _ in range(200):
        s = sample_human(scene_cfg, rng)
        caps, names = s["capsules"], s["capsule_names"]
        assert names[:3] == ["torso", "upper_arm", "forearm"]
        torso, upper, fore = caps[0], caps[1], caps[2]
        bottom, top = torso[:3], torso[3:6]
        dist = np.linalg.norm(bottom[:2])
        assert scene_cfg.torso_distance[0] - 1e-9 <= dist <= scene_cfg.torso_distance[1] + 1e-9
        az = np.degrees(np.arctan2(bottom[1], bottom[0]))
        assert scene_cfg.torso_azimuth_deg[0] - 1e-9 <= az <= scene_cfg.torso_azimuth_deg[1] + 1e-9
        assert top[:2] == pytest.approx(bottom[:2])  # vertical
        assert torso[6] == scene_cfg.torso_radius
        lens = (np.linalg.norm(upper[3:6] - upper[:3]), np.linalg.norm(fore[3:6] - fore[:3]))
        assert any(np.allclose(lens, t) for t in scene_cfg.arm_types)
        np.testing.assert_allclose(upper[3:6], fore[:3])  # elbow shared
        hand = fore[3:6]
        # forearm points toward the robot (horizontally closer to the base than the elbow)
        assert np.linalg.norm(hand[:2]) < np.linalg.norm(fore[:2])
        # goal: goal_offset from the hand toward the base axis, EE z axis at the hand
        g, R = s["goal_position"], s["goal_rotation"]
        assert np.linalg.norm(hand - g) == pytest.approx(scene_cfg.goal_offset)
        assert g[2] == pytest.approx(hand[2])
        assert np.linalg.norm(g[:2]) < np.linalg.norm(hand[:2])
        np.testing.assert_allclose(R[:, 2], (hand - g) / np.linalg.norm(hand - g), atol=1e-12)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)


def test_extra_obstacles_extend_the_set(scene_cfg, rng):
    import dataclasses

    cfg = dataclasses.replace(scene_cfg, extra_obstacles=2)
    s = sample_human(cfg, rng)
    assert s["capsules"].shape == (5, 7) and s["capsule_names"][3:] == ["extra_0", "extra_1"]


def _scene_dict():
    return {
        "scene_id": "a",
        "q_start": [0.0, -1.57, 0.0, -1.57, 0.0, 0.0],
        "goal_position": [0.4, 0.1, 0.3],
        "goal_rotation": np.eye(3).tolist(),
        "capsules": [{"name": "torso", "p1": [0.7, 0, 0], "p2": [0.7, 0, 0.5], "radius": 0.15}],
    }


def test_scene_json_round_trip_and_pose9():
    s = scene_from_dict(_scene_dict())
    assert s.capsules.shape == (1, 7)
    assert scene_to_dict(scene_from_dict(scene_to_dict(s))) == scene_to_dict(s)
    np.testing.assert_allclose(s.goal_pose9, [0.4, 0.1, 0.3, 1, 0, 0, 0, 1, 0])
    assert goal_pose9(np.zeros((2, 3)), np.tile(np.eye(3), (2, 1, 1))).shape == (2, 9)


@pytest.mark.parametrize(
    ("patch", "msg"),
    [
        ({"q_start": [0.0] * 5}, "'q_start' must have shape \\[6\\]"),
        ({"q_start": [float("inf"), 0, 0, 0, 0, 0]}, "'q_start'"),
        ({"goal_position": [0, float("nan"), 0]}, "NaN"),
        ({"goal_rotation": [[1, 0, 0], [0, 1, 0], [0, 0, -1]]}, "proper rotation"),
        ({"goal_rotation": [[2, 0, 0], [0, 1, 0], [0, 0, 1]]}, "proper rotation"),
        ({"capsules": [{"p1": [0, 0, 0], "p2": [0, 0, 1], "radius": -1}]}, "'radius' must be"),
        ({"capsules": [{"p1": [0, 0], "p2": [0, 0, 1], "radius": 0.1}]}, "'p1' must have"),
        ({"scene_id": ""}, "scene_id"),
    ],
)
def test_scene_validation_errors_name_the_field(patch, msg):
    d = _scene_dict()
    d.update(patch)
    with pytest.raises(SceneError, match=msg):
        scene_from_dict(d)
    d = _scene_dict()
    del d["goal_position"]
    with pytest.raises(SceneError, match="missing key 'goal_position'"):
        scene_from_dict(d)


def test_load_scenes_json_jsonl_and_errors(tmp_path):
    good = _scene_dict()
    bad = dict(good, scene_id="b", q_start=[9.0] * 5)
    (tmp_path / "one.json").write_text(json.dumps(good))
    assert [s.scene_id for s in load_scenes(tmp_path / "one.json")] == ["a"]
    (tmp_path / "many.jsonl").write_text(json.dumps(good) + "\n" + json.dumps(bad) + "\n{oops\n")
    out = load_scenes(tmp_path / "many.jsonl")
    assert out[0].scene_id == "a"
    assert isinstance(out[1], SceneError) and "'b'" in str(out[1])
    assert isinstance(out[2], SceneError) and "invalid JSON" in str(out[2])
    (tmp_path / "empty.json").write_text("  \n")
    with pytest.raises(SceneError, match="empty"):
        load_scenes(tmp_path / "empty.json")
