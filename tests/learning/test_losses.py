import dataclasses

import numpy as np
import pytest
import torch

from hatraj.core.config import JerkConfig, from_params
from hatraj.learning.losses import diffusion_mse_loss, jerk_loss, jerk_weights, third_difference


@pytest.fixture(scope="module")
def jcfg(params):
    return from_params(JerkConfig, params["jerk"], "jerk")


def _poly(coeffs, T=16):
    t = torch.arange(T, dtype=torch.float64)
    q = sum(c * t**i for i, c in enumerate(coeffs))
    return q[None, :, None].repeat(1, 1, 6) * 0.01 + torch.linspace(-1, 1, 6, dtype=torch.float64)


def test_jerk_is_zero_on_a_quadratic_and_exact_on_a_cubic(robot, jcfg):
    quad = _poly([0.3, 1.0, 0.5])
    loss, _ = jerk_loss(robot.chain, quad, jcfg)
    assert float(loss) == pytest.approx(0.0, abs=1e-9)
    # q = 0.01 * c3 t^3 per joint: third difference = 0.01 * 6 c3 at every t
    c3 = 0.2
    cub = _poly([0.0, 0.0, 0.0, c3])
    d3 = third_difference(cub)
    np.testing.assert_allclose(d3.numpy(), 0.01 * 6 * c3, atol=1e-12)
    flat = dataclasses.replace(jcfg, time_gain=0.0, manip_gain=0.0)
    loss, info = jerk_loss(robot.chain, cub, flat)
    # unit weights except the joint weights, which average 1 per waypoint: sum_j w_j = 6
    expected = 6 * (0.01 * 6 * c3 / flat.dt**3) ** 2
    assert float(loss) == pytest.approx(expected, rel=1e-9)
    assert info["jerk_ms"] == pytest.approx(expected, rel=1e-9)


def test_jerk_gradients_flow_and_sample_weights_scale(robot, jcfg):
    q = (torch.randn(3, 16, 6, dtype=torch.float64) * 0.1).requires_grad_(True)
    loss, _ = jerk_loss(robot.chain, q, jcfg)
    loss.backward()
    assert torch.isfinite(q.grad).all() and q.grad.abs().sum() > 0
    w = torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64)
    half, _ = jerk_loss(robot.chain, q.detach(), jcfg, w)
    first, _ = jerk_loss(robot.chain, q.detach()[:1], jcfg)
    assert float(half) == pytest.approx(float(first) / 3)


def test_jerk_weights_behave_as_documented(robot, jcfg):
    T = 20
    good = torch.tensor([0.3, -1.2, 1.3, -1.0, 1.2, 0.4], dtype=torch.float64)
    singular = torch.tensor([0.3, -1.2, 0.0, -1.0, 1.2, 0.4], dtype=torch.float64)  # elbow
    q = torch.stack([good.expand(T, 6), singular.expand(T, 6)])
    w_time, w_manip, w_joint = jerk_weights(robot.chain, q, jcfg)
    assert w_time.shape == (T - 3,) and torch.all(torch.diff(w_time) > 0)
    assert float(w_time[0]) == pytest.approx(1.0)
    assert float(w_time[-1]) == pytest.approx(1.0 + jcfg.time_gain)
    assert torch.all(w_manip[1] > w_manip[0])  # lower manipulability, larger weight
    assert w_joint.shape == (2, T - 3, 6)
    torch.testing.assert_close(w_joint.mean(-1), torch.ones(2, T - 3, dtype=torch.float64))
    assert not w_joint.requires_grad


def test_mse_excludes_the_fixed_start():
    eps = torch.zeros(2, 8, 6)
    hat = torch.zeros(2, 8, 6)
    hat[:, 0] = 10.0
    loss, info = diffusion_mse_loss(eps, hat)
    assert float(loss) == 0.0 and info["loss_mse"] == 0.0
    hat[:, 3] = 1.0
    assert float(diffusion_mse_loss(eps, hat)[0]) == pytest.approx(1 / 7)
