import numpy as np
import pinocchio as pin
import pytest
import torch

from hatraj.robot.kinematics import (
    ee_jacobian,
    forward_kinematics,
    joint_turns,
    log3,
    manipulability,
    pose_error,
    translational_jacobian,
    wrap_to_pi,
)


@pytest.fixture(scope="module")
def qs():
    return np.random.default_rng(0).uniform(-np.pi, np.pi, (1000, 6))


def test_numpy_fk_jacobian_manipulability_match_pinocchio(robot, qs):
    chain = robot.chain
    fk = forward_kinematics(chain, qs)
    J = ee_jacobian(chain, qs, fk)
    man = manipulability(J)
    for i, q in enumerate(qs):
        p, R = robot.fk(q)
        assert np.abs(fk.ee_pos[i] - p).max() < 1e-6
        assert np.abs(log3(R.T @ fk.ee_rot[i])).max() < 1e-6
        np.testing.assert_allclose(J[i], robot.jacobian(q), atol=1e-9)
        assert man[i] == pytest.approx(robot.manipulability(q), abs=1e-9)
    # joint frames too (capsules hang from them)
    M = robot.joint_placements(qs[0])
    for j in range(7):
        np.testing.assert_allclose(fk.joint_pos[0, j], M[j].translation, atol=1e-9)
        np.testing.assert_allclose(fk.joint_rot[0, j], M[j].rotation, atol=1e-9)


def test_torch_fk_matches_pinocchio_float64_and_float32(robot, qs):
    chain = robot.chain
    q64 = torch.tensor(qs, dtype=torch.float64)
    fk64 = forward_kinematics(chain, q64)
    ref = np.stack([robot.fk(q)[0] for q in qs])
    assert np.abs(fk64.ee_pos.numpy() - ref).max() < 1e-6
    refR = np.stack([robot.fk(q)[1] for q in qs])
    ang = np.linalg.norm(log3(np.swapaxes(refR, -1, -2) @ fk64.ee_rot.numpy()), axis=-1)
    assert ang.max() < 1e-6
    fk32 = forward_kinematics(chain, q64.float())
    assert fk32.ee_pos.dtype == torch.float32
    assert np.abs(fk32.ee_pos.numpy() - ref).max() < 1e-4


def test_any_leading_shape_and_gradients(robot):
    q = torch.randn(3, 5, 6, dtype=torch.float64, requires_grad=True)
    fk = forward_kinematics(robot.chain, q)
    assert fk.ee_pos.shape == (3, 5, 3) and fk.joint_rot.shape == (3, 5, 7, 3, 3)
    Jv = translational_jacobian(robot.chain, q)
    assert Jv.shape == (3, 5, 3, 6)
    m = manipulability(ee_jacobian(robot.chain, q))
    (fk.ee_pos.sum() + m.sum()).backward()
    assert torch.isfinite(q.grad).all() and q.grad.abs().sum() > 0
    with pytest.raises(ValueError, match=r"\[\.\.\., 6\]"):
        forward_kinematics(robot.chain, torch.zeros(3, 5))


def test_torch_jacobian_matches_finite_differences(robot):
    q = torch.tensor([0.3, -1.2, 1.0, -0.5, 0.7, 0.2], dtype=torch.float64)
    J = ee_jacobian(robot.chain, q)
    eps = 1e-6
    for j in range(6):
        dq = torch.zeros(6, dtype=torch.float64)
        dq[j] = eps
        dp = (
            forward_kinematics(robot.chain, q + dq).ee_pos
            - forward_kinematics(robot.chain, q - dq).ee_pos
        ) / (2 * eps)
        torch.testing.assert_close(J[:3, j], dp, atol=1e-6, rtol=0)


@pytest.mark.parametrize("angle", [0.0, 1e-7, 0.3, 2.0, np.pi - 1e-5, np.pi])
def test_log3_matches_pinocchio(angle):
    rng = np.random.default_rng(3)
    for _ in range(20):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        R = pin.exp3(axis * angle)
        w = log3(R)
        # at exactly pi the sign of the axis is arbitrary: compare rotations
        np.testing.assert_allclose(pin.exp3(w), R, atol=1e-7)
        if angle < np.pi - 1e-3:
            np.testing.assert_allclose(w, pin.log3(R), atol=1e-7)


def test_pose_error_zero_at_goal_and_wrap(robot):
    q = np.array([0.1, -0.8, 1.1, 0.3, -0.4, 2.0])
    fk = forward_kinematics(robot.chain, q)
    assert np.abs(pose_error(fk.ee_pos, fk.ee_rot, fk.ee_pos, fk.ee_rot)).max() < 1e-12
    w = wrap_to_pi(np.array([3.5, -3.5, 7.0, np.pi]))
    assert np.all(w >= -np.pi) and np.all(w < np.pi)
    np.testing.assert_allclose(np.cos(w), np.cos([3.5, -3.5, 7.0, np.pi]), atol=1e-12)


def test_joint_turns_reach_the_same_pose_within_the_limits(robot):
    """Each turn changes one joint by +-2 pi, stays within the URDF's limits (ur5_robot.urdf:
    +-2 pi, the elbow +-pi: never turned) and puts the EE where ``q`` does; with +-pi
    limits there is none."""
    q = np.array([3.1, -0.4, 1.2, -3.0, 0.0, 1.5])
    lo, hi = robot.chain.lower, robot.chain.upper
    turns = joint_turns(q, lo, hi)
    changed = np.abs(turns - q) > 1e-12
    assert np.all(changed.sum(1) == 1) and not changed[:, 2].any()
    np.testing.assert_allclose(np.abs((turns - q)[changed]), 2 * np.pi)
    assert np.all((turns >= lo) & (turns <= hi))
    assert len(turns) == 6  # joints 0, 1, 3, 5 one side each, joint 4 (at 0) both sides
    a, b = forward_kinematics(robot.chain, q), forward_kinematics(robot.chain, turns)
    np.testing.assert_allclose(b.ee_pos, np.broadcast_to(a.ee_pos, b.ee_pos.shape), atol=1e-9)
    np.testing.assert_allclose(b.ee_rot, np.broadcast_to(a.ee_rot, b.ee_rot.shape), atol=1e-9)
    assert joint_turns(q, np.full(6, -np.pi), np.full(6, np.pi)).shape == (0, 6)
    # toward a start: only the turns that bring their joint nearer to it
    start = np.array([-3.0, 3.1, 0.0, 3.0, 0.5, -2.0])
    near = joint_turns(q, lo, hi, toward=start)
    j = np.argmax(np.abs(near - q) > 1e-12, axis=1)
    assert sorted(j.tolist()) == [0, 1, 3, 5]  # joint 4 (0 -> +-2 pi) is farther from 0.5
    assert np.all(np.abs(near - start)[np.arange(len(j)), j] < np.abs(q - start)[j])
