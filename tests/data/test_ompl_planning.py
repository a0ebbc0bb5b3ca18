import numpy as np
import pytest

from hatraj.data import ompl_planning as planning
from hatraj.data.ompl_planning import plan_path, reseed_ompl, seed_ompl
from hatraj.robot.kinematics import forward_kinematics


def _seed() -> int:
    """Seed OMPL for this process unless an earlier test did (OMPL seeds once)."""
    if not planning._SEEDED:
        seed_ompl(11)
    return planning._SEEDED[0]


UP = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])


def _wall(collision):
    """A ball next to the EE, in the way of the base joint sweeping from -1 to 1 rad."""
    top = forward_kinematics(collision.chain, UP).ee_pos
    return np.array([[*top, *(top + [0.0, 0.0, 0.05]), 0.04]])


@pytest.mark.parametrize("planner", ["rrt", "rrtstar", "rrtconnect"])
def test_planners_find_valid_paths_around_an_obstacle(collision, planner):
    reseed_ompl(11)  # as a fresh process: the stream does not depend on the tests before
    obs = _wall(collision)
    a, b = UP.copy(), UP.copy()
    a[0], b[0] = -1.0, 1.0
    assert not collision.is_segment_valid(a, b, obs)
    # RRT and RRT* search the dataset's box (+-pi, as generate does), RRTConnect the limits
    box = None if planner == "rrtconnect" else collision.box(np.pi)
    out = plan_path(collision, obs, a, b, planner, 3000, 0.0, 0.2, True, False, True, box=box)
    assert out.reason == "ok" and out.iterations > 0
    lo, hi = box if box is not None else (collision.lower, collision.upper)
    assert np.all((out.path >= lo) & (out.path <= hi))
    assert np.array_equal(out.path[0], a) and np.array_equal(out.path[-1], b)
    for q1, q2 in zip(out.path[:-1], out.path[1:]):
        assert collision.is_segment_valid(q1, q2, obs)


def test_plan_reports_invalid_endpoints_and_unknown_planner(collision):
    _seed()
    folded = np.array([0.0, -np.pi / 2, np.pi, 0.0, 0.0, 0.0])
    out = plan_path(collision, None, folded, UP, "rrt", 10, 0.0, 0.05, False, False, True)
    assert out.path is None and out.reason == "start_invalid"
    out = plan_path(collision, None, UP, folded, "rrt", 10, 0.0, 0.05, False, False, True)
    assert out.reason == "goal_invalid"
    with pytest.raises(ValueError, match="planner must be one of"):
        plan_path(collision, None, UP, UP, "prm", 10, 0.0, 0.05, False, False, True)


def test_seed_ompl_refuses_a_second_seed():
    first = _seed()
    seed_ompl(first)  # the same seed again is a no-op
    with pytest.raises(RuntimeError, match="already seeded"):
        seed_ompl(first + 1)


def test_reseed_ompl_repeats_the_plans_of_a_fresh_seed(collision):
    obs = _wall(collision)
    a, b = UP.copy(), UP.copy()
    a[0], b[0] = -1.0, 1.0

    def plan():
        box = collision.box(np.pi)
        return plan_path(
            collision, obs, a, b, "rrt", 3000, 0.0, 0.2, False, False, True, box=box
        ).path

    planning.reseed_ompl(5)
    first, second = plan(), plan()
    planning.reseed_ompl(5)
    again = plan()
    assert not np.array_equal(first, second)  # one stream: the next plan draws anew
    assert np.array_equal(first, again)  # reset: the same draws as after the first seed
    assert planning._SEEDED == [5]


def test_a_goal_set_joins_one_of_its_members_bit_exact(collision):
    """``q_goal [G, 6]``: the path ends exactly on one member of the set (the invalid ones
    dropped); a start set likewise."""
    reseed_ompl(11)
    obs = _wall(collision)
    a = UP.copy()
    a[0] = -1.0
    folded = np.array([0.0, -np.pi / 2, np.pi, 0.0, 0.0, 0.0])  # in collision with itself
    goals = np.stack([folded, UP + [1.0, 0, 0, 0, 0, 0], UP + [1.0, 0.1, 0, 0, 0, 0]])
    out = plan_path(collision, obs, a, goals, "rrtconnect", 3000, 0.0, 0.2, True, False, True)
    assert out.reason == "ok"
    assert np.array_equal(out.path[0], a)
    assert any(np.array_equal(out.path[-1], g) for g in goals[1:])
    for q1, q2 in zip(out.path[:-1], out.path[1:]):
        assert collision.is_segment_valid(q1, q2, obs)
    back = plan_path(collision, obs, goals, a, "rrtconnect", 3000, 0.0, 0.2, True, False, True)
    assert any(np.array_equal(back.path[0], g) for g in goals[1:])
    assert np.array_equal(back.path[-1], a)
    none = plan_path(collision, obs, a, folded[None], "rrt", 10, 0.0, 0.05, False, False, True)
    assert none.reason == "goal_invalid"
