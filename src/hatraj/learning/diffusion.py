"""DDPM noise schedules and the paper's closed-form diffusion identities (pure functions).

Trajectories are ``[batch, horizon, dof]``; timesteps ``k`` are integer tensors ``[batch]`` in
``0 .. K-1`` (the paper's k = 1..K shifted by one: index ``K-1`` is the noisiest).
"""

from __future__ import annotations

import dataclasses
import math

import torch

__all__ = [
    "NoiseSchedule",
    "add_noise",
    "make_schedule",
    "posterior_mean",
    "predict_x0",
    "renoise",
]


@dataclasses.dataclass
class NoiseSchedule:
    """``betas [K]``, ``alphas = 1 - betas``, ``alpha_bar = cumprod(alphas)`` (float64)."""

    betas: torch.Tensor
    alphas: torch.Tensor
    alpha_bar: torch.Tensor

    @property
    def steps(self) -> int:
        return int(self.betas.shape[0])

    def to(self, device: torch.device | str) -> NoiseSchedule:
        return NoiseSchedule(*(t.to(device) for t in (self.betas, self.alphas, self.alpha_bar)))


def make_schedule(
    kind: str, steps: int, beta_start: float, beta_end: float, cosine_s: float
) -> NoiseSchedule:
    """ "cosine" (Nichol & Dhariwal 2021, betas clipped to 0.999) or "linear" beta schedule."""
    if steps < 1:
        raise ValueError(f"diffusion steps must be >= 1, got {steps}")
    if kind == "cosine":
        t = torch.arange(steps + 1, dtype=torch.float64) / steps
        f = torch.cos((t + cosine_s) / (1 + cosine_s) * math.pi / 2) ** 2
        betas = (1 - f[1:] / f[:-1]).clamp(1e-8, 0.999)
    elif kind == "linear":
        betas = torch.linspace(beta_start, beta_end, steps, dtype=torch.float64)
    else:
        raise ValueError(f"diffusion.schedule must be 'cosine' or 'linear', got {kind!r}")
    alphas = 1 - betas
    return NoiseSchedule(betas, alphas, torch.cumprod(alphas, 0))


def _at(v: torch.Tensor, k: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    out = v.to(like.device)[k].to(like.dtype)
    return out.reshape(-1, *([1] * (like.ndim - 1)))


def add_noise(
    sched: NoiseSchedule, x0: torch.Tensor, k: torch.Tensor, eps: torch.Tensor
) -> torch.Tensor:
    """The paper's ``noiseInjectionEqu``: sqrt(a_bar_k) x0 + sqrt(1 - a_bar_k) eps."""
    ab = _at(sched.alpha_bar, k, x0)
    return ab.sqrt() * x0 + (1 - ab).sqrt() * eps


def predict_x0(
    sched: NoiseSchedule, xk: torch.Tensor, k: torch.Tensor, eps_hat: torch.Tensor
) -> torch.Tensor:
    """The paper's ``consistencyFunction``: (x_k - sqrt(1 - a_bar_k) eps_hat) / sqrt(a_bar_k)."""
    ab = _at(sched.alpha_bar, k, xk)
    return (xk - (1 - ab).sqrt() * eps_hat) / ab.sqrt()


def renoise(
    sched: NoiseSchedule, x0_hat: torch.Tensor, k: torch.Tensor, eps: torch.Tensor
) -> torch.Tensor:
    """The paper's ``teacherGuidedState`` (and Algorithm 2's re-noising): same as
    :func:`add_noise`, with a predicted clean trajectory and a given noise."""
    return add_noise(sched, x0_hat, k, eps)


def posterior_mean(
    sched: NoiseSchedule, xk: torch.Tensor, k: torch.Tensor, eps_hat: torch.Tensor
) -> torch.Tensor:
    """The paper's ``meanDiffusion``: (x_k - beta_k / sqrt(1 - a_bar_k) eps_hat) / sqrt(a_k)."""
    b = _at(sched.betas, k, xk)
    a = _at(sched.alphas, k, xk)
    ab = _at(sched.alpha_bar, k, xk)
    return (xk - b / (1 - ab).sqrt() * eps_hat) / a.sqrt()
