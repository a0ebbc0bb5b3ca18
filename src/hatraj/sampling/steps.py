"""One step object per sampling method, in the style of diffusers' schedulers.

Each holds its ``timesteps`` (decreasing, noisiest first) and maps the current network-space
state ``x [B, T, 6]`` and the network's noise prediction ``eps [B, T, 6]`` at loop step
``m`` to ``(x_next, x0_hat)``; the loop (:func:`hatraj.sampling.loop.sample_loop`) calls the
network, records ``x0_hat`` and returns the last ``x_next``. Guidance and the projections
come in as hooks (:class:`~hatraj.sampling.guidance.Guide`,
:class:`~hatraj.sampling.projections.TrajectorySpace`).
"""

from __future__ import annotations

import abc

import torch

from hatraj.learning.diffusion import NoiseSchedule, posterior_mean, predict_x0, renoise
from hatraj.sampling.guidance import Guide
from hatraj.sampling.projections import TrajectorySpace

__all__ = ["ConsistencyStep", "DDIMStep", "DDPMStep", "SamplerStep"]


def _eps_from_x0(
    sched: NoiseSchedule, xk: torch.Tensor, k: torch.Tensor, x0: torch.Tensor
) -> torch.Tensor:
    """The noise that maps ``x0`` to ``xk`` at ``k`` (inverse of ``consistencyFunction``)."""
    ab = sched.alpha_bar.to(xk.device)[k].to(xk.dtype).reshape(-1, 1, 1)
    return (xk - ab.sqrt() * x0) / (1 - ab).sqrt()


def _full(x: torch.Tensor, k: int) -> torch.Tensor:
    return torch.full((x.shape[0],), k, device=x.device, dtype=torch.long)


class SamplerStep(abc.ABC):
    """Base: ``timesteps`` and ``schedule``; each method defines :meth:`__call__`."""

    def __init__(self, schedule: NoiseSchedule, timesteps: list[int]) -> None:
        self.schedule = schedule
        self.timesteps = list(timesteps)

    @abc.abstractmethod
    def __call__(
        self,
        m: int,
        x: torch.Tensor,
        eps: torch.Tensor,
        space: TrajectorySpace,
        guide: Guide,
        generator: torch.Generator | None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Loop step ``m`` (timestep ``timesteps[m]``): ``(x_next, x0_hat)``, each
        ``[B, T, 6]`` in network space."""


class DDPMStep(SamplerStep):
    """Guided DDPM ancestral step (the paper's ``meanDiffusion``, guided mean,
    ``reverseDiffusion``) over every timestep ``K - 1 ... 0``.

    The mean is written through the clean estimate so that it can be kept within the joint
    limits (identical to the eps form while the clamp is inactive; at the noisiest steps
    ``1 / sqrt(alpha_bar_k)`` makes the unclamped estimate explode); guidance moves the
    mean; noise ``sqrt(beta_k) z`` except at the last step, whose mean is projected.
    ``x0_hat`` is the raw clean estimate."""

    def __init__(self, schedule: NoiseSchedule) -> None:
        super().__init__(schedule, list(reversed(range(schedule.steps))))

    def __call__(self, m, x, eps, space, guide, generator):
        sched, k = self.schedule, self.timesteps[m]
        kk = _full(x, k)
        x0_hat = predict_x0(sched, x, kk, eps)
        x0 = space.project(x0_hat.clone())
        mu = guide(posterior_mean(sched, x, kk, _eps_from_x0(sched, x, kk, x0)), k, m)
        if k > 0:
            z = torch.randn(mu.shape, generator=generator, device=mu.device)
            mu = mu + sched.betas[k].to(mu.dtype).sqrt() * z
        else:  # the returned trajectory stays within the joint limits
            mu = space.project(mu)
        return space.impose(mu), x0_hat


class ConsistencyStep(SamplerStep):
    """Few-step consistency sampling (the paper's Algorithm 2) at ``timesteps``.

    Clean estimate ``f_theta(q^{k_m}, k_m)`` (``consistencyFunction``) with the ends
    imposed, one guidance step on it, the projections, and unless last a re-noise to
    ``k_{m+1}``; ``x0_hat`` is the projected estimate (the last one is the result)."""

    def __init__(self, schedule: NoiseSchedule, timesteps: tuple[int, ...] | list[int]) -> None:
        ks = list(timesteps)
        if not ks or any(a <= b for a, b in zip(ks[:-1], ks[1:])) or ks[-1] < 0:
            raise ValueError(f"timesteps must be strictly decreasing and >= 0, got {ks}")
        if ks[0] >= schedule.steps:
            raise ValueError(f"timesteps must be < diffusion steps {schedule.steps}, got {ks[0]}")
        super().__init__(schedule, ks)

    def __call__(self, m, x, eps, space, guide, generator):
        sched, k = self.schedule, self.timesteps[m]
        x0 = space.impose(predict_x0(sched, x, _full(x, k), eps))
        x0 = space.impose(space.project(guide(x0, k, m)))
        if m == len(self.timesteps) - 1:
            return x0, x0
        z = torch.randn(x0.shape, generator=generator, device=x0.device)
        return space.impose(renoise(sched, x0, _full(x, self.timesteps[m + 1]), z)), x0


class DDIMStep(SamplerStep):
    """Deterministic DDIM (eta = 0) through every timestep: the probability-flow path whose
    endpoint the consistency function is distilled to reproduce (Algorithm 1's teacher jump
    ``teacherGuidedState`` with n = 1, repeated). The last state is clamped to the joint
    limits; no smoothing (use no guidance: for tests and analysis)."""

    def __init__(self, schedule: NoiseSchedule) -> None:
        super().__init__(schedule, list(reversed(range(schedule.steps))))

    def __call__(self, m, x, eps, space, guide, generator):
        sched, k = self.schedule, self.timesteps[m]
        kk = _full(x, k)
        x0 = predict_x0(sched, x, kk, eps)
        if k > 0:
            return space.impose(renoise(sched, x0, kk - 1, eps)), x0
        return space.clamp(space.impose(x0)), x0
