"""Anticipating the handover: the minimum-jerk fit of a reaching goal and what a replan aims
at while the hand travels."""

import dataclasses

import numpy as np
import pytest

from hatraj.core.config import check_params
from hatraj.data.human_motion import GoalMotion, HumanMotion, exp3
from hatraj.data.moving import minimum_jerk
from hatraj.data.scene import Scene
from hatraj.planner.anticipation import anticipated_goal, fit_minimum_jerk, reach_capsules
from hatraj.planner.replan import predicted_capsules
from hatraj.robot.kinematics import rotation_angle

P0 = np.array([0.5, -0.3, 0.1])
PF = np.array([0.3, 0.2, 0.45])
ONSET, DURATION = 0.2, 0.8
TURN = np.array([0.0, 0.0, 0.9])  # rad: the goal turns about z along the reach


def _reach_scene(onset=ONSET, duration=DURATION) -> Scene:
    """A goal and a forearm moving along a straight minimum-jerk reach (keyframes every
    10 ms; at rest before and after)."""
    t = np.linspace(0.0, onset + duration + 0.5, 151)
    s = minimum_jerk((t - onset) / duration)
    pos = P0 + s[:, None] * (PF - P0)
    rot = np.stack([exp3(si * TURN) for si in s])
    elbow = np.array([0.7, -0.4, 0.0])
    caps = np.stack(
        [[[*(elbow + 0.5 * si * (PF - P0)), *(pos[i] + [0.05, 0, 0]), 0.04]] for i, si in
         enumerate(s)]
    )  # fmt: skip
    human = HumanMotion(t, caps, ("forearm",))
    goal = GoalMotion(t, pos, rot)
    return Scene("reach", np.zeros(6), pos[0], rot[0], caps[0], ["forearm"], human, goal)


@pytest.fixture()
def follow(params):
    return check_params(params).follow


def test_the_fit_recovers_a_reach_from_its_first_half():
    t = np.arange(0.0, ONSET + 0.45 * DURATION, 1 / 30)
    p = P0 + minimum_jerk((t - ONSET) / DURATION)[:, None] * (PF - P0)
    fit = fit_minimum_jerk(t, p, (0.2, 3.0))
    assert fit.t0 == pytest.approx(ONSET, abs=1e-3)
    assert fit.duration == pytest.approx(DURATION, abs=1e-3)
    np.testing.assert_allclose(fit.pf, PF, atol=1e-3)
    assert fit.rms < 1e-4


def test_a_replan_aims_at_the_end_of_the_reach_while_the_hand_travels(follow):
    scene = _reach_scene()
    end_pos, end_rot = PF, exp3(TURN)
    a = anticipated_goal(scene, ONSET + 0.5 * DURATION, follow)
    assert a.predicted and 0.45 < a.phase < 0.55
    assert np.linalg.norm(a.position - end_pos) < 0.005
    assert float(rotation_angle(a.rotation, end_rot)) < np.radians(1.0)
    # the goal now is 0.2 m away from there
    assert np.linalg.norm(scene.at(ONSET + 0.5 * DURATION).goal_position - end_pos) > 0.2


@pytest.mark.parametrize("t", [0.0, 0.15, ONSET + 0.1 * DURATION, ONSET + DURATION + 0.2])
def test_before_the_reach_early_in_it_or_after_it_the_goal_now(follow, t):
    scene = _reach_scene()
    a = anticipated_goal(scene, t, follow)
    assert not a.predicted
    np.testing.assert_array_equal(a.position, scene.at(t).goal_position)


def test_no_anticipation_or_a_path_the_model_does_not_explain_gives_the_goal_now(follow):
    scene = _reach_scene()
    t = ONSET + 0.5 * DURATION
    off = dataclasses.replace(follow, anticipation="none")
    assert not anticipated_goal(scene, t, off).predicted
    # a goal going round a circle at constant speed: no straight minimum-jerk reach
    tt = np.linspace(0.0, 2.0, 201)
    pos = np.stack([0.4 + 0.2 * np.cos(3 * tt), 0.2 * np.sin(3 * tt), 0.3 + 0 * tt], 1)
    circle = dataclasses.replace(
        scene, goal_motion=GoalMotion(tt, pos, np.repeat(np.eye(3)[None], len(tt), 0))
    )
    a = anticipated_goal(circle, 1.5, follow)
    assert not a.predicted and a.rms > follow.anticipation_residual_m


def test_the_capsules_sweep_slows_with_the_reach(follow):
    """Near the reach's end the fitted sweep stops where the hand stops; a constant-velocity
    sweep runs on past it."""
    scene = _reach_scene()
    t = ONSET + 0.8 * DURATION
    a = anticipated_goal(scene, t, follow)
    assert a.predicted
    sweep = reach_capsules(scene, t, a, 0.3, 4)
    assert sweep.shape == (4, 7)
    np.testing.assert_allclose(sweep[0], scene.at(t).capsules[0], atol=1e-12)
    truth = scene.at(t + 0.3).capsules[0]
    constant = predicted_capsules(scene, t, 0.3, 4, 0.1)
    assert np.abs(sweep[-1, :6] - truth[:6]).max() < 0.003
    assert np.abs(constant[-1, :6] - truth[:6]).max() > 0.02
    np.testing.assert_array_equal(sweep[:, 6], scene.at(t).capsules[0, 6])
    none = dataclasses.replace(a, fit=None)
    assert reach_capsules(scene, t, none, 0.3, 4) is None


def test_bad_anticipation_settings_are_named(params):
    from hatraj.core.config import ConfigError

    for key, value in [
        ("anticipation", "kalman"),
        ("anticipation_min_phase", 1.0),
        ("anticipation_duration_s", [1.0, 0.5]),
        ("goal_choice", "closest"),
    ]:
        bad = {**params, "follow": {**params["follow"], key: value}}
        with pytest.raises(ConfigError, match=f"follow.{key}"):
            check_params(bad)
