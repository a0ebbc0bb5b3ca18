import math

import pytest
import torch

from hatraj.data.metrics import joint_jerk_ms
from hatraj.learning.datamodule import straight_line
from hatraj.sampling import smoothing_projection


def _smooth_batch(B=3, T=32, modes=(1, 3)):
    g = torch.Generator().manual_seed(0)
    q0, q1 = torch.rand(B, 6, generator=g) - 0.5, torch.rand(B, 6, generator=g) - 0.5
    s = torch.linspace(0, 1, T, dtype=torch.float64)
    q = straight_line(q0.double(), q1.double(), T)
    for k in modes:
        amp = torch.rand(B, 1, 6, generator=g).double() * 0.2
        q = q + amp * torch.sin(math.pi * k * s)[None, :, None]
    return q


def test_smoothing_projection_keeps_the_ends_and_low_modes_exactly():
    q = _smooth_batch()
    out = smoothing_projection(q, 4)
    torch.testing.assert_close(out, q, rtol=0, atol=1e-12)  # modes 1 and 3 lie in the span
    noisy = q + 0.05 * torch.randn(q.shape, generator=torch.Generator().manual_seed(1)).double()
    p = smoothing_projection(noisy, 4)
    assert torch.equal(p[:, 0], noisy[:, 0]) and torch.equal(p[:, -1], noisy[:, -1])
    torch.testing.assert_close(smoothing_projection(p, 4), p, rtol=0, atol=1e-12)  # idempotent
    # the projection removes the noise's high modes: jerk falls by orders of magnitude and
    # the projected path is closer to the clean one than the noisy input is
    jn, jp = joint_jerk_ms(noisy.numpy(), 0.04), joint_jerk_ms(p.numpy(), 0.04)
    assert (jp < 1e-2 * jn).all()
    assert ((p - q).norm(dim=(1, 2)) < (noisy - q).norm(dim=(1, 2))).all()


def test_smoothing_projection_off_and_bad_shapes():
    q = _smooth_batch(T=16)
    assert smoothing_projection(q, 0) is q
    assert smoothing_projection(q, 14) is q  # T - 2 modes span every interior waypoint
    with pytest.raises(ValueError, match="batch, horizon, 6"):
        smoothing_projection(q[0], 3)


@pytest.mark.parametrize("fixed_goal", [True, False])
def test_covariant_gradient_is_smooth_keeps_the_ends_and_the_norm(fixed_goal):
    from hatraj.sampling.guidance import covariant_gradient, metric_inverse

    T = 32
    g = torch.zeros(3, T, 6, dtype=torch.float64)
    g[:, 12, 1] = 1.0  # the spike a collision hinge gives at one waypoint
    g[1, 20, 4] = -0.5
    out = covariant_gradient(g, "acceleration", fixed_goal)
    assert torch.allclose(out.flatten(1).norm(dim=1), g.flatten(1).norm(dim=1))
    assert torch.all(out[:, 0] == 0)
    if fixed_goal:
        assert torch.all(out[:, -1] == 0)
    # the spike becomes a bump of the same sign spread over the trajectory, far smoother
    assert torch.all(out[0, 1:-1, 1] > 0)
    assert joint_jerk_ms(out, 0.04).max() < 1e-2 * joint_jerk_ms(g, 0.04).min()
    # A^-1 is the inverse of the metric K^T K (eigenvalues of A^-1 scaled to <= 1)
    inv = metric_inverse(T, "acceleration", fixed_goal, dtype=torch.float64)
    assert inv.shape == ((T - 2, T - 2) if fixed_goal else (T - 1, T - 1))
    assert torch.allclose(inv, inv.T)
    assert torch.linalg.eigvalsh(inv).max() == pytest.approx(1.0)
    assert torch.linalg.eigvalsh(inv).min() > 0
    # euclidean is the paper's plain gradient
    assert torch.equal(covariant_gradient(g, "euclidean", fixed_goal), g)
    with pytest.raises(ValueError, match="metric"):
        metric_inverse(T, "jerk", fixed_goal)


def test_guide_step_in_a_metric_moves_along_the_smooth_direction():
    from hatraj.sampling.guidance import guide_step

    T = 24
    x = torch.zeros(2, T, 6, dtype=torch.float64)
    target = torch.zeros(T, 6, dtype=torch.float64)
    target[10, 2] = 1.0

    def cost(q):  # pulls one waypoint only: plain gradient = a spike there
        return ((q - target) ** 2).sum((1, 2))

    plain = guide_step(x, cost, lambda z: z, 0.1, 0.0, fixed_goal=True)
    smooth = guide_step(x, cost, lambda z: z, 0.1, 0.0, fixed_goal=True, metric="acceleration")
    moved = (plain - x)[0, :, 2]
    assert torch.count_nonzero(moved) == 1
    bent = (smooth - x)[0, :, 2]
    assert torch.all(bent[1:-1] > 0) and bent[0] == 0 and bent[-1] == 0
    assert (smooth - x).norm() == pytest.approx(float((plain - x).norm()))
    # still a descent direction of the cost
    assert float(cost(smooth)[0]) < float(cost(x)[0])
