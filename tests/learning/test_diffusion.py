import pytest
import torch

from hatraj.learning.diffusion import add_noise, make_schedule, posterior_mean, predict_x0, renoise


@pytest.mark.parametrize("kind", ["cosine", "linear"])
def test_schedules(kind):
    s = make_schedule(kind, 200, 1e-4, 0.02, 0.008)
    assert s.steps == 200
    assert torch.all(s.betas > 0) and torch.all(s.betas < 1)
    assert torch.all(torch.diff(s.alpha_bar) < 0)
    torch.testing.assert_close(s.alpha_bar, torch.cumprod(1 - s.betas, 0))
    with pytest.raises(ValueError, match="schedule"):
        make_schedule("sigmoid", 10, 1e-4, 0.02, 0.008)


def test_identities_on_hand_numbers():
    s = make_schedule("linear", 4, 0.1, 0.4, 0.0)  # betas 0.1, 0.2, 0.3, 0.4
    x0 = torch.full((1, 2, 1), 2.0, dtype=torch.float64)
    eps = torch.full_like(x0, 0.5)
    k = torch.tensor([1])
    ab = 0.9 * 0.8
    xk = add_noise(s, x0, k, eps)
    torch.testing.assert_close(xk, torch.full_like(x0, ab**0.5 * 2 + (1 - ab) ** 0.5 * 0.5))
    torch.testing.assert_close(predict_x0(s, xk, k, eps), x0)  # consistencyFunction inverts
    torch.testing.assert_close(renoise(s, x0, k, eps), xk)  # teacherGuidedState
    mu = posterior_mean(s, xk, k, eps)
    ref = (xk - 0.2 / (1 - ab) ** 0.5 * 0.5) / 0.8**0.5  # meanDiffusion
    torch.testing.assert_close(mu, ref)
