"""Samplers: constraint-guided DDPM reverse process (the paper's ``meanDiffusion``,
``reverseDiffusion`` and guided mean). Guidance is a cost function passed in.

Shapes: a :class:`Condition` holds ``S`` scenes; a call draws ``n`` candidates per scene and
returns ``trajectories [S, n, T, 6]`` in rad. Internally the sampler works on normalized
trajectories ``[S * n, T, 6]``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch

from hatraj.collision import CollisionModel
from hatraj.config import GuidanceConfig
from hatraj.data import FeatureNormalizer
from hatraj.diffusion import NoiseSchedule, posterior_mean, predict_x0, renoise

__all__ = [
    "Condition",
    "CostFn",
    "EpsFn",
    "SampleResult",
    "consistency_sample",
    "constraint_cost",
    "ddim_sample",
    "ddpm_sample",
    "guidance_eta",
    "guide_step",
]

CostFn = Callable[[torch.Tensor], torch.Tensor]  # q [B, T, 6] rad -> cost [B]
EpsFn = Callable[[torch.Tensor, torch.Tensor, "Condition"], torch.Tensor]


@dataclasses.dataclass
class Condition:
    """Raw (unnormalized) conditions of ``S`` scenes: ``q_start [S, 6]`` rad,
    ``goal_pose9 [S, 9]``, ``capsules [S, N, 7]`` m, ``capsule_mask [S, N]``."""

    q_start: torch.Tensor
    goal_pose9: torch.Tensor
    capsules: torch.Tensor
    capsule_mask: torch.Tensor

    def __post_init__(self) -> None:
        S = self.q_start.shape[0]
        for name, shape in (
            ("q_start", (S, 6)),
            ("goal_pose9", (S, 9)),
        ):
            if tuple(getattr(self, name).shape) != shape:
                raise ValueError(
                    f"{name} must be {list(shape)}, got {list(getattr(self, name).shape)}"
                )
        if self.capsules.ndim != 3 or self.capsules.shape[0] != S or self.capsules.shape[2] != 7:
            raise ValueError(f"capsules must be [{S}, N, 7], got {list(self.capsules.shape)}")
        if tuple(self.capsule_mask.shape) != tuple(self.capsules.shape[:2]):
            raise ValueError("capsule_mask must be [S, N] like capsules")

    @property
    def scenes(self) -> int:
        return int(self.q_start.shape[0])

    def repeat(self, n: int) -> Condition:
        """Each scene repeated ``n`` times (scene-major): ``S`` -> ``S * n``."""
        return Condition(*(t.repeat_interleave(n, dim=0) for t in dataclasses.astuple(self)))

    def to(self, device: torch.device | str, dtype: torch.dtype = torch.float32) -> Condition:
        return Condition(
            self.q_start.to(device, dtype),
            self.goal_pose9.to(device, dtype),
            self.capsules.to(device, dtype),
            self.capsule_mask.to(device),
        )

    @classmethod
    def from_scenes(cls, scenes: Sequence[Any]) -> Condition:
        """Conditions of :class:`hatraj.scene.Scene` objects, capsules zero-padded + mask."""
        n_max = max(len(s.capsules) for s in scenes)
        caps = torch.zeros(len(scenes), n_max, 7)
        mask = torch.zeros(len(scenes), n_max, dtype=torch.bool)
        for i, s in enumerate(scenes):
            caps[i, : len(s.capsules)] = torch.as_tensor(s.capsules, dtype=torch.float32)
            mask[i, : len(s.capsules)] = True
        return cls(
            torch.as_tensor(np.stack([s.q_start for s in scenes]), dtype=torch.float32),
            torch.as_tensor(np.stack([s.goal_pose9 for s in scenes]), dtype=torch.float32),
            caps,
            mask,
        )

    @classmethod
    def from_batch(cls, batch: dict[str, torch.Tensor]) -> Condition:
        return cls(batch["q_start"], batch["goal_pose9"], batch["capsules"], batch["capsule_mask"])


@dataclasses.dataclass
class SampleResult:
    """``trajectories [S, n, T, 6]`` (rad); optionally the clean-estimate chain
    ``x0_chain [steps, S, n, T, 6]`` (rad) at ``timesteps``."""

    trajectories: torch.Tensor
    x0_chain: torch.Tensor | None
    timesteps: list[int]


def constraint_cost(collision: CollisionModel, cond: Condition) -> CostFn:
    """``C`` of the paper's guided mean: the collision model's environment + self + table
    cost summed over the horizon, for candidates laid out like ``cond`` (``B = S * n``
    rows, each with its own scene's capsules)."""

    def cost(q: torch.Tensor) -> torch.Tensor:
        c = collision.cost(q, cond.capsules[:, None], cond.capsule_mask[:, None])
        return c.sum(-1)

    return cost


def guidance_eta(cfg: GuidanceConfig, k: int, steps: int) -> float:
    """``eta_k = scale * (1 - k / K) ** power`` (``k = K - 1`` noisiest, 0 cleanest)."""
    return cfg.scale * (1.0 - k / steps) ** cfg.power


def guide_step(
    x: torch.Tensor,
    cost: CostFn,
    normalizer: FeatureNormalizer,
    eta: float,
    max_grad_norm: float,
    stats: dict[str, float] | None = None,
) -> torch.Tensor:
    """One guidance update ``x - eta * grad_x C(q(x))`` on normalized ``x [B, T, 6]``; the
    gradient is clipped per trajectory to ``max_grad_norm``; waypoint 0 is not moved.
    ``stats["guidance_s"]`` accumulates the wall time spent here (when given)."""
    if eta <= 0:
        return x
    t0 = time.perf_counter() if stats is not None else 0.0
    out = _guide(x, cost, normalizer, eta, max_grad_norm)
    if stats is not None:
        if out.is_cuda:
            torch.cuda.synchronize()
        stats["guidance_s"] = stats.get("guidance_s", 0.0) + time.perf_counter() - t0
    return out


def _guide(
    x: torch.Tensor, cost: CostFn, normalizer: FeatureNormalizer, eta: float, max_grad_norm: float
) -> torch.Tensor:
    with torch.enable_grad():
        xg = x.detach().requires_grad_(True)
        c = cost(normalizer.joints_inv(xg))
        (grad,) = torch.autograd.grad(c.sum(), xg)
    grad = grad.clone()
    grad[:, 0] = 0
    if max_grad_norm > 0:
        norm = grad.flatten(1).norm(dim=1).clamp_min(1e-12)
        grad = grad * (max_grad_norm / norm).clamp(max=1.0)[:, None, None]
    return x - eta * grad


def _limits(normalizer: FeatureNormalizer) -> tuple[torch.Tensor, torch.Tensor]:
    lo = normalizer.joints(torch.full_like(normalizer.joint_mean, -math.pi))
    hi = normalizer.joints(torch.full_like(normalizer.joint_mean, math.pi))
    return lo, hi


def _eps_from_x0(
    sched: NoiseSchedule, xk: torch.Tensor, k: torch.Tensor, x0: torch.Tensor
) -> torch.Tensor:
    """The noise that maps ``x0`` to ``xk`` at ``k`` (inverse of ``consistencyFunction``)."""
    ab = sched.alpha_bar.to(xk.device)[k].to(xk.dtype).reshape(-1, 1, 1)
    return (xk - ab.sqrt() * x0) / (1 - ab).sqrt()


def _initial_noise(
    cond: Condition,
    n: int,
    normalizer: FeatureNormalizer,
    horizon: int,
    generator: torch.Generator | None,
) -> tuple[Condition, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Repeated condition, normalized start, joint limits and N(0, I) noise with the start
    imposed, ``x [S * n, T, 6]``."""
    rep = cond.repeat(n)
    start = normalizer.joints(rep.q_start)
    lo, hi = _limits(normalizer)
    x = torch.randn(rep.scenes, horizon, 6, generator=generator, device=cond.q_start.device)
    x[:, 0] = start
    return rep, start, lo, hi, x


def _result(
    x: torch.Tensor,
    normalizer: FeatureNormalizer,
    rep: Condition,
    scenes: int,
    n: int,
    chain: list[torch.Tensor] | None,
    ks: list[int],
) -> SampleResult:
    """Normalized ``x [S * n, T, 6]`` -> rad ``[S, n, T, 6]`` with the exact start."""
    q = normalizer.joints_inv(x)
    q[:, 0] = rep.q_start
    T = q.shape[1]
    out_chain = torch.stack(chain).reshape(len(chain), scenes, n, T, 6) if chain else None
    return SampleResult(q.reshape(scenes, n, T, 6), out_chain, ks)


@torch.no_grad()
def ddpm_sample(
    eps_fn: EpsFn,
    normalizer: FeatureNormalizer,
    sched: NoiseSchedule,
    cond: Condition,
    n: int,
    horizon: int,
    cost: CostFn | None = None,
    guidance: GuidanceConfig | None = None,
    generator: torch.Generator | None = None,
    return_chain: bool = False,
    stats: dict[str, float] | None = None,
) -> SampleResult:
    """Guided DDPM ancestral sampling, ``K = sched.steps`` steps.

    Per step: eps_hat, mean mu (``meanDiffusion``), guided mean ``mu - eta_k grad C(mu)``,
    then ``q^{k-1} = mu~ + sqrt(beta_k) z`` (``reverseDiffusion``; no noise at the last step);
    q_start is re-imposed every step; the clean estimate is kept within [-pi, pi] before the
    mean is formed, and so is the returned trajectory."""
    device = cond.q_start.device
    rep, start, lo, hi, x = _initial_noise(cond, n, normalizer, horizon, generator)
    B = rep.scenes
    chain, ks = [], []
    sched = sched.to(device)
    use_guide = cost is not None and guidance is not None and guidance.scale > 0
    for k in reversed(range(sched.steps)):
        kk = torch.full((B,), k, device=device, dtype=torch.long)
        eps = eps_fn(x, kk, rep)
        if return_chain:
            chain.append(normalizer.joints_inv(predict_x0(sched, x, kk, eps)))
            ks.append(k)
        # meanDiffusion, written through the clean estimate so that it can be kept within
        # the joint limits (identical to the eps form while the clamp is inactive; at the
        # noisiest steps 1/sqrt(alpha_bar_k) makes the unclamped estimate explode)
        x0 = predict_x0(sched, x, kk, eps)
        x0 = torch.maximum(torch.minimum(x0, hi), lo)
        mu = posterior_mean(sched, x, kk, _eps_from_x0(sched, x, kk, x0))
        if use_guide:
            mu = guide_step(
                mu,
                cost,
                normalizer,
                guidance_eta(guidance, k, sched.steps),
                guidance.max_grad_norm,
            )
        if k > 0:
            z = torch.randn(mu.shape, generator=generator, device=device)
            mu = mu + sched.betas[k].to(mu.dtype).sqrt() * z
        else:  # the returned trajectory stays within the joint limits
            mu = torch.maximum(torch.minimum(mu, hi), lo)
        x = mu
        x[:, 0] = start
    return _result(x, normalizer, rep, cond.scenes, n, chain if return_chain else None, ks)


@torch.no_grad()
def consistency_sample(
    eps_fn: EpsFn,
    normalizer: FeatureNormalizer,
    sched: NoiseSchedule,
    cond: Condition,
    n: int,
    horizon: int,
    timesteps: tuple[int, ...],
    cost: CostFn | None = None,
    guidance: GuidanceConfig | None = None,
    generator: torch.Generator | None = None,
    return_chain: bool = False,
    stats: dict[str, float] | None = None,
) -> SampleResult:
    """Few-step consistency sampling (the paper's Algorithm 2), ``timesteps`` decreasing
    from the noisiest (``K - 1``) to 0.

    Per step m: clean estimate ``f_theta(q^{k_m}, k_m)`` (``consistencyFunction``), impose
    q_start, one guidance step on the estimate (``eta_m`` from ``guidance`` with ``k_m``),
    impose q_start, clamp joints to [-pi, pi], and unless last re-noise to ``k_{m+1}``."""
    ks = list(timesteps)
    if not ks or any(a <= b for a, b in zip(ks[:-1], ks[1:])) or ks[-1] < 0:
        raise ValueError(f"timesteps must be strictly decreasing and >= 0, got {ks}")
    if ks[0] >= sched.steps:
        raise ValueError(f"timesteps must be < diffusion steps {sched.steps}, got {ks[0]}")
    device = cond.q_start.device
    rep, start, lo, hi, x = _initial_noise(cond, n, normalizer, horizon, generator)
    B = rep.scenes
    sched = sched.to(device)
    use_guide = cost is not None and guidance is not None and guidance.scale > 0
    chain = []
    x0 = x
    for m, k in enumerate(ks):
        kk = torch.full((B,), k, device=device, dtype=torch.long)
        x0 = predict_x0(sched, x, kk, eps_fn(x, kk, rep))
        x0[:, 0] = start
        if use_guide:
            x0 = guide_step(
                x0,
                cost,
                normalizer,
                guidance_eta(guidance, k, sched.steps),
                guidance.max_grad_norm,
            )
        x0 = torch.maximum(torch.minimum(x0, hi), lo)
        x0[:, 0] = start
        if return_chain:
            chain.append(normalizer.joints_inv(x0))
        if m < len(ks) - 1:
            nxt = torch.full((B,), ks[m + 1], device=device, dtype=torch.long)
            z = torch.randn(x0.shape, generator=generator, device=device)
            x = renoise(sched, x0, nxt, z)
            x[:, 0] = start
    return _result(x0, normalizer, rep, cond.scenes, n, chain if return_chain else None, ks)


@torch.no_grad()
def ddim_sample(
    eps_fn: EpsFn,
    normalizer: FeatureNormalizer,
    sched: NoiseSchedule,
    cond: Condition,
    n: int,
    horizon: int,
    generator: torch.Generator | None = None,
) -> SampleResult:
    """Deterministic DDIM (eta = 0) through every timestep: the probability-flow path whose
    endpoint the consistency function is distilled to reproduce (Algorithm 1's teacher jump
    ``teacherGuidedState`` with n = 1, repeated). No guidance; for tests and analysis."""
    rep, start, lo, hi, x = _initial_noise(cond, n, normalizer, horizon, generator)
    sched = sched.to(x.device)
    for k in reversed(range(sched.steps)):
        kk = torch.full((rep.scenes,), k, device=x.device, dtype=torch.long)
        eps = eps_fn(x, kk, rep)
        x0 = predict_x0(sched, x, kk, eps)
        x = renoise(sched, x0, kk - 1, eps) if k > 0 else x0
        x[:, 0] = start
    x = torch.maximum(torch.minimum(x, hi), lo)
    return _result(x, normalizer, rep, cond.scenes, n, None, [])
