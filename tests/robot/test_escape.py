"""Ways out of a margin or a contact: straight moves on which no close pair closes in."""

import numpy as np

from hatraj.robot.escape import opens_up, separation_escape
from hatraj.robot.kinematics import forward_kinematics

UP = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
# a generic configuration: at the upright one a vertical forearm beside the tool has zero
# first-order distance gradients (no direction separates it to first order)
Q = UP + np.array([0.3, 0.4, -0.6, 0.2, 0.5, 0.1])


def _arm_at_tool(collision, q, depth: float) -> np.ndarray:
    """A forearm capsule ``[1, 7]`` beside the tool of ``q``, ``depth`` m into the robot's
    capsules (negative: that far clear of them)."""
    tool = forward_kinematics(collision.chain, q).ee_pos
    out = np.array([tool[0], tool[1], 0.0]) / np.linalg.norm(tool[:2])
    cap = np.array([[*(tool + 0.3 * out - [0, 0, 0.1]), *(tool + 0.3 * out + [0, 0, 0.1]), 0.0]])
    d = collision.fast.distances(q[None], cap, 10.0)[0].min()
    cap[0, 6] = d + depth
    return cap


def test_a_person_pressed_into_the_robot_is_left_without_pressing_further(collision):
    for depth in (0.01, 0.005, -0.005):  # in contact, touching the margin, inside the clearance
        arm = _arm_at_tool(collision, Q, depth)
        rng = np.random.default_rng(0)
        way = separation_escape(
            collision, Q, arm, [0.05, 0.1, 0.2, 0.4, 0.8], 16, rng, collision.cfg.margin_slack
        )
        assert way is not None and way.shape == (2, 6)
        np.testing.assert_array_equal(way[0], Q)
        assert collision.is_valid(way[1], arm)  # out: strictly valid
        dense = collision.densify(way[None])[0]
        assert opens_up(collision, dense, arm, collision.cfg.margin_slack)
        d = collision.fast.distances(dense, arm, 10.0)[0].reshape(len(dense), -1).min(1)
        assert d[-1] > d[0] and np.all(np.diff(d) >= -collision.cfg.margin_slack - 1e-12)


def test_a_move_into_the_person_does_not_open_up(collision):
    arm = _arm_at_tool(collision, Q, 0.005)
    # the shoulder lifted or lowered: whichever way closes in on the arm
    qs = np.stack([Q + s * np.array([0, 0.2, 0, 0, 0, 0]) for s in np.linspace(0, 1, 20)])
    d = collision.fast.distances(qs, arm, 10.0)[0].reshape(len(qs), -1).min(1)
    closing = qs if d[-1] < d[0] else qs[::-1]
    assert not opens_up(collision, closing, arm, collision.cfg.margin_slack)
    # a strictly valid start is its own way out
    far = _arm_at_tool(collision, Q, -0.1)
    rng = np.random.default_rng(0)
    way = separation_escape(collision, Q, far, [0.1], 4, rng, collision.cfg.margin_slack)
    assert way is not None and way.shape == (1, 6)
