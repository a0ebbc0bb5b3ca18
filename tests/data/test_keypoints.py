"""A body tracker's keypoints -> capsules: a round trip on a known pose, a camera-frame scene
equal to the base-frame one, and bad keypoints refused naming the field."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hatraj.data.keypoints import (
    CAPSULES,
    KEYPOINTS,
    KeypointError,
    capsules_to_keypoints,
    keypoints_to_capsules,
    rigid_transform,
)
from hatraj.data.scene import SceneError, scene_from_dict

POSE = {  # a person 0.7 m in front of the robot, right hand raised toward it (m)
    "pelvis": [0.7, 0.0, 0.0],
    "neck": [0.7, 0.0, 0.5],
    "left_shoulder": [0.7, 0.18, 0.45],
    "right_shoulder": [0.7, -0.18, 0.45],
    "left_elbow": [0.7, 0.22, 0.18],
    "right_elbow": [0.55, -0.2, 0.3],
    "left_wrist": [0.72, 0.22, -0.05],
    "right_wrist": [0.4, -0.2, 0.35],
}
RADII = {"torso": 0.15, "upper_arm": 0.05, "forearm": 0.045}


def _scene(kp: dict) -> dict:
    return {
        "scene_id": "kp",
        "q_start": [0.0, -1.57, 1.2, -1.2, -1.57, 0.0],
        "goal_position": [0.35, -0.2, 0.35],
        "goal_rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
        "human_keypoints": kp,
    }


def test_round_trip_on_a_known_pose():
    caps, names = keypoints_to_capsules(POSE, RADII)
    assert names == [c[0] for c in CAPSULES] and caps.shape == (5, 7)
    torso = caps[names.index("torso")]
    np.testing.assert_allclose(torso, [*POSE["pelvis"], *POSE["neck"], 0.15])
    fore = caps[names.index("right_forearm")]
    np.testing.assert_allclose(fore, [*POSE["right_elbow"], *POSE["right_wrist"], 0.045])
    back = capsules_to_keypoints(caps, names)
    assert back == {k: [float(x) for x in v] for k, v in POSE.items()}
    sig, _ = keypoints_to_capsules(POSE, RADII, sigma={"right_wrist": 0.02})
    assert sig[names.index("right_forearm"), 6] == pytest.approx(0.065)  # Z_d of the capsule
    assert sig[names.index("torso"), 6] == pytest.approx(0.15)


def test_a_camera_frame_scene_equals_the_base_frame_one():
    a = math.radians(30)
    T = np.eye(4)  # camera -> base: 30 deg about z, 1.2 m up, 0.4 m back
    T[:3, :3] = [[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]]
    T[:3, 3] = [-0.4, 0.1, 1.2]
    inv = np.linalg.inv(T)
    cam = {k: (inv[:3, :3] @ np.asarray(v) + inv[:3, 3]).tolist() for k, v in POSE.items()}
    base = scene_from_dict(_scene({"points": POSE, "radii": RADII}))
    seen = scene_from_dict(
        json.loads(
            json.dumps(
                _scene({"frame": "camera", "extrinsic": T.tolist(), "points": cam, "radii": RADII})
            )
        )
    )
    np.testing.assert_allclose(seen.capsules, base.capsules, atol=1e-9)
    assert seen.capsule_names == base.capsule_names
    moving = scene_from_dict(_scene({"t": [0.0, 0.5], "points": [POSE, POSE], "radii": RADII}))
    assert moving.human_motion is not None and len(moving.human_motion.t) == 2


@pytest.mark.parametrize(
    ("kp", "named"),
    [
        ({"points": {k: v for k, v in POSE.items() if k != "left_wrist"}}, "missing 'left_wrist'"),
        ({"points": {**POSE, "neck": [0.7, float("nan"), 0.5]}}, "points.neck"),
        ({"points": {**POSE, "nose": [0, 0, 0]}}, "unknown keypoint(s) nose"),
        ({"frame": "camera", "points": POSE}, "extrinsic"),
        ({"frame": "camera", "extrinsic": (2 * np.eye(4)).tolist(), "points": POSE}, "rigid"),
        ({"points": POSE, "radii": {"torso": -1}}, "radii.torso"),
        ({"points": POSE, "sigma": {"neck": "big"}}, "sigma.neck"),
    ],
)
def test_bad_keypoints_are_refused_naming_the_field(kp, named):
    with pytest.raises(SceneError) as e:
        scene_from_dict(_scene(kp))
    assert named in str(e.value) and "human_keypoints" in str(e.value)


def test_bad_keypoints_exit_2_from_the_command_line(tmp_path, capsys):
    from hatraj.cli import main

    f = tmp_path / "s.json"
    f.write_text(json.dumps(_scene({"points": {**POSE, "neck": [0.7, None, 0.5]}})))
    assert main(["show", str(f), "--out", str(tmp_path / "x.png")]) == 2
    assert "points.neck" in capsys.readouterr().err
    with pytest.raises(KeypointError, match="rigid"):
        rigid_transform(np.diag([1, 1, -1, 1]), "extrinsic")
    assert set(KEYPOINTS) == set(POSE)
