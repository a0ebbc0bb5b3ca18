"""The compiled constraint cost and its analytic gradient (:mod:`hatraj.robot.fast_cost`)."""

from __future__ import annotations

import numpy as np
import torch

from hatraj.robot.fast_cost import cost_and_gradient
from hatraj.robot.kinematics import forward_kinematics


def _close_scene(collision):
    """Configurations near the table, the robot itself and two obstacle capsules."""
    up = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
    fk = forward_kinematics(collision.chain, up)
    elbow, wrist = fk.joint_pos[3], fk.joint_pos[5]
    obs = np.array(
        [
            [*(elbow + [0.05, -0.2, 0.0]), *(elbow + [0.05, 0.2, 0.0]), 0.05],
            [*(wrist + [0.0, 0.0, 0.06]), *(wrist + [0.1, 0.0, 0.12]), 0.03],
        ]
    )
    rng = np.random.default_rng(3)
    q = np.concatenate(
        [
            up + 0.25 * rng.normal(size=(40, 6)),
            np.array([0.0, -0.1, 0.3, -1.6, -1.5, 0.0]) + 0.2 * rng.normal(size=(20, 6)),
            np.array([0.0, -1.0, 2.6, -1.6, 0.0, 0.0]) + 0.2 * rng.normal(size=(20, 6)),
        ]
    )
    return q, obs


def test_the_gradient_is_the_cost_s_finite_difference(collision):
    q, obs = _close_scene(collision)
    c, g = cost_and_gradient(collision, q, obs)
    assert (c > 0).sum() > 40  # most configurations are inside the margin
    h = 1e-6
    fd = np.empty_like(g)
    for k in range(6):
        e = np.zeros(6)
        e[k] = h
        up = cost_and_gradient(collision, q + e, obs)[0]
        fd[:, k] = (up - cost_and_gradient(collision, q - e, obs)[0]) / (2 * h)
    # a hinge or a closest-point switch inside the step: a few entries differ, most agree
    agree = np.abs(fd - g) <= 1e-5 + 1e-4 * np.abs(g)
    assert agree.mean() > 0.97
    assert np.abs(g).max() > 1e-3


def test_the_torch_call_keeps_dtype_and_agrees_with_numpy(collision):
    q, obs = _close_scene(collision)
    c, g = cost_and_gradient(collision, q, obs)
    qt = torch.tensor(q, dtype=torch.float32, requires_grad=True)
    ct = collision.cost(qt, torch.tensor(obs, dtype=torch.float32))
    assert ct.dtype == torch.float32 and ct.shape == (len(q),)
    (gt,) = torch.autograd.grad(ct.sum(), qt)
    assert gt.dtype == torch.float32
    np.testing.assert_allclose(ct.detach().numpy(), c, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(gt.numpy(), g, rtol=1e-3, atol=1e-4)
    # the backward pass scales by the upstream gradient
    q64 = torch.tensor(q, requires_grad=True)
    (g2,) = torch.autograd.grad((3.0 * collision.cost(q64, torch.tensor(obs))).sum(), q64)
    np.testing.assert_allclose(g2.numpy(), 3.0 * g, rtol=1e-12, atol=1e-12)
    with torch.no_grad():
        np.testing.assert_allclose(collision.cost(q64, torch.tensor(obs)).numpy(), c)


def test_masked_obstacles_cost_nothing(collision):
    q, obs = _close_scene(collision)
    both = np.broadcast_to(obs, (len(q), 2, 7))
    mask = np.zeros((len(q), 2), dtype=bool)
    mask[:, 0] = True
    c, g = cost_and_gradient(collision, q, both, mask)
    c1, g1 = cost_and_gradient(collision, q, obs[:1])
    np.testing.assert_array_equal(c, c1)
    np.testing.assert_array_equal(g, g1)
    c0, _ = cost_and_gradient(collision, q, None)
    assert (c >= c0).all() and (c > c0).any()


def test_read_only_and_broadcast_inputs_reuse_the_compiled_kernel(collision):
    """Views (read-only, broadcast) are copied to the kernel's types, never compiled anew:
    a second specialisation would compile for seconds inside a user's planning call."""
    from hatraj.robot import fast_cost

    q, obs = _close_scene(collision)
    cost_and_gradient(collision, q, obs)
    n = len(fast_cost._cost_grad.signatures)
    ro_q, ro_obs = q.copy(), obs.copy()
    ro_q.flags.writeable = ro_obs.flags.writeable = False
    c, _ = cost_and_gradient(collision, ro_q, ro_obs)
    batched = np.broadcast_to(obs, (len(q), *obs.shape))
    cb, _ = cost_and_gradient(collision, q, batched, np.ones((len(q), len(obs)), bool))
    cost_and_gradient(collision, q[:, ::-1][:, ::-1], obs, np.ones(len(obs), bool))
    assert len(fast_cost._cost_grad.signatures) == n
    np.testing.assert_array_equal(c, cb)
