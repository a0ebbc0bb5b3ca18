import pytest
import torch

from hatraj.learning.unet import ObstacleEncoder, TemporalUNet


def _net():
    torch.manual_seed(0)
    return TemporalUNet(6, 16, 16, (1, 2, 4), 5, 8, 32, 32)


def test_unet_shapes_and_condition_dependence():
    net = _net()
    x = torch.randn(3, 16, 6)
    k = torch.tensor([0, 5, 19])
    q, g = torch.randn(3, 6), torch.randn(3, 9)
    caps, mask = torch.randn(3, 4, 7), torch.ones(3, 4, dtype=torch.bool)
    out = net(x, k, q, g, caps, mask)
    assert out.shape == (3, 16, 6)
    out2 = net(x, k, q, g + 1.0, caps, mask)
    assert not torch.allclose(out, out2)  # the goal condition is used
    out3 = net(x, k + 1, q, g, caps, mask)
    assert not torch.allclose(out, out3)  # the timestep is used
    with pytest.raises(ValueError, match=r"x must be \[batch, 16, 6\]"):
        net(torch.randn(3, 12, 6), k, q, g, caps, mask)
    with pytest.raises(ValueError, match="divisible"):
        TemporalUNet(6, 18, 16, (1, 2, 4), 5, 8, 32, 32)


def test_obstacle_encoder_is_permutation_invariant_and_ignores_padding():
    torch.manual_seed(0)
    enc = ObstacleEncoder(7, 64, 64)
    caps = torch.randn(2, 5, 7)
    mask = torch.tensor([[True, True, True, False, False], [True] * 5])
    f = enc(caps, mask)
    perm = torch.tensor([2, 0, 1, 3, 4])
    torch.testing.assert_close(enc(caps[:, perm], mask[:, perm]), f)
    junk = caps.clone()
    junk[0, 3:] = 1e3  # padded entries can hold anything
    torch.testing.assert_close(enc(junk, mask), f)
    torch.testing.assert_close(enc(caps[:1, :3], mask[:1, :3]), f[:1])
    assert enc(torch.zeros(2, 0, 7), torch.zeros(2, 0, dtype=torch.bool)).abs().sum() == 0
