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
