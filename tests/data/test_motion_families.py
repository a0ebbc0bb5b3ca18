"""Human-motion families beyond our reach generator: each draws what it names."""

import json

import numpy as np
import pytest

from hatraj.cli import main
from hatraj.core.config import ConfigError, check_params
from hatraj.data.motion_families import MOTION_FAMILIES, draw_motion_scenes
from hatraj.data.moving import draw_moving_scenes


@pytest.fixture(scope="module")
def typed(params):
    return check_params(params)


def _hands(scene) -> np.ndarray:
    return scene.human_motion.capsules[:, 2, 3:6]  # the forearm's far end


def _off_chord(hands: np.ndarray) -> float:
    a, b = hands[0], hands[-1]
    w = (hands - a) @ (b - a) / max(float(np.sum((b - a) ** 2)), 1e-12)
    return float(np.linalg.norm(a + np.clip(w, 0, 1)[:, None] * (b - a) - hands, axis=1).max())


@pytest.mark.parametrize("family", [f for f in MOTION_FAMILIES if f != "straight"])
def test_every_family_starts_untouched_and_the_goal_rides_the_hand(family, collision, typed):
    scenes = draw_motion_scenes(
        collision, typed.scene, typed.moving, typed.motions, family, 2, seed=7
    )
    for i, s in enumerate(scenes):
        assert s.scene_id == f"{family}-7-{i:05d}" and s.moving
        hm = s.human_motion
        assert collision.is_valid(s.q_start, hm.capsules.reshape(-1, 7))
        np.testing.assert_allclose(
            np.linalg.norm(s.goal_motion.position - _hands(s), axis=1), typed.scene.goal_offset
        )
        assert np.all(np.diff(hm.t) > 0) and hm.t[0] == 0.0


def test_curved_reaches_leave_the_straight_line_our_generator_draws(collision, typed):
    curved = draw_motion_scenes(
        collision, typed.scene, typed.moving, typed.motions, "curved", 3, seed=3
    )
    straight = draw_moving_scenes(collision, typed.scene, typed.moving, 3, seed=3)
    assert max(_off_chord(_hands(s)) for s in curved) > 0.01  # on a curve, centimetres off
    assert max(_off_chord(_hands(s)) for s in straight) <= typed.moving.arm_fit_tol + 1e-9
    same = draw_motion_scenes(
        collision, typed.scene, typed.moving, typed.motions, "straight", 3, seed=3
    )
    for a, b in zip(same, straight):  # straight is our generator, scene for scene
        assert a.scene_id == b.scene_id
        np.testing.assert_array_equal(a.human_motion.capsules, b.human_motion.capsules)


def test_step_sway_withdraw_and_retarget_move_as_they_say(collision, typed):
    m = typed.motions
    for s in draw_motion_scenes(collision, typed.scene, typed.moving, m, "step", 2, seed=5):
        torso = s.human_motion.capsules[:, 0, :2]  # the torso's foot, horizontally
        d0, d1 = np.linalg.norm(torso[0]), np.linalg.norm(torso[-1])
        assert m.step_m[0] - 1e-9 <= d0 - d1 <= m.step_m[1] + 1e-9
    for s in draw_motion_scenes(collision, typed.scene, typed.moving, m, "sway", 2, seed=5):
        late = _hands(s)[s.human_motion.t >= s.end_time - m.sway_s + 0.3]
        spread = np.linalg.norm(late - late.mean(0), axis=1).max()
        assert 0.2 * m.sway_m[0] < spread < 2.5 * m.sway_m[1]
    for s in draw_motion_scenes(collision, typed.scene, typed.moving, m, "withdraw", 2, seed=5):
        h = _hands(s)
        peak = int(np.argmax(np.linalg.norm(h - h[0], axis=1)))
        assert np.linalg.norm(h[-1] - h[0]) < 0.02 < np.linalg.norm(h[peak] - h[0])
    for s in draw_motion_scenes(collision, typed.scene, typed.moving, m, "correct", 2, seed=5):
        h = _hands(s)
        # the first reach ends off the final hand by motions.offset_m and holds there
        speed = np.linalg.norm(np.diff(h, axis=0), axis=1) / np.diff(s.human_motion.t)
        still = np.nonzero((speed < 1e-3) & (np.arange(len(speed)) > 5))[0]
        held = h[still[0]]
        assert m.offset_m[0] * 0.99 <= np.linalg.norm(held - h[-1])


def test_scenes_cli_draws_a_family_and_names_a_bad_one(tmp_path, capsys):
    out = tmp_path / "s.jsonl"
    argv = ["scenes", "--moving", "--motion", "curved", "--n", "1", "--seed", "2"]
    assert main([*argv, "--out", str(out)]) == 0
    row = json.loads(out.read_text().splitlines()[0])
    assert row["scene_id"] == "curved-2-00000" and "human_motion" in row
    bad = ["scenes", "--moving", "--motion", "spiral", "--n", "1", "--out", str(out)]
    assert main(bad) == 2
    assert "--motion must be one of" in capsys.readouterr().err


def test_bad_family_settings_are_named(params):
    import copy

    p = copy.deepcopy(params)
    p["motions"]["retarget_phase"] = [0.5, 1.5]
    with pytest.raises(ConfigError, match=r"motions\.retarget_phase"):
        check_params(p)
    p = copy.deepcopy(params)
    p["motions"]["step_m"] = [0.2, 0.1]
    with pytest.raises(ConfigError, match=r"motions\.step_m"):
        check_params(p)
