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
from hatraj.data import FeatureNormalizer, straight_line
from hatraj.diffusion import NoiseSchedule, posterior_mean, predict_x0, renoise

__all__ = [
    "Condition",
    "ConstraintCost",
    "CostFn",
    "EpsFn",
    "SampleResult",
    "TrajectorySpace",
    "consistency_sample",
    "constraint_cost",
    "ddim_sample",
    "ddpm_sample",
    "guidance_eta",
    "guide_step",
    "smoothing_projection",
]

CostFn = Callable[[torch.Tensor], torch.Tensor]  # q [B, T, 6] rad -> cost [B]
EpsFn = Callable[[torch.Tensor, torch.Tensor, "Condition"], torch.Tensor]


@dataclasses.dataclass
class Condition:
    """Raw (unnormalized) conditions of ``S`` scenes: ``q_start [S, 6]`` rad,
    ``goal_pose9 [S, 9]``, ``capsules [S, N, 7]`` m, ``capsule_mask [S, N]``, and the IK goal
    configuration ``q_goal [S, 6]`` rad (the max-manipulability valid IK solution: used by
    models trained with ``model.condition_q_goal``, ``diffusion.inpaint_goal`` or the
    ``residual`` parameterization; ignored otherwise)."""

    q_start: torch.Tensor
    goal_pose9: torch.Tensor
    capsules: torch.Tensor
    capsule_mask: torch.Tensor
    q_goal: torch.Tensor

    def __post_init__(self) -> None:
        S = self.q_start.shape[0]
        for name, shape in (("q_start", (S, 6)), ("goal_pose9", (S, 9)), ("q_goal", (S, 6))):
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
            q_start=self.q_start.to(device, dtype),
            goal_pose9=self.goal_pose9.to(device, dtype),
            capsules=self.capsules.to(device, dtype),
            capsule_mask=self.capsule_mask.to(device),
            q_goal=self.q_goal.to(device, dtype),
        )

    @classmethod
    def from_scenes(cls, scenes: Sequence[Any], q_goal: np.ndarray | None = None) -> Condition:
        """Conditions of :class:`hatraj.scene.Scene` objects, capsules zero-padded + mask;
        ``q_goal [S, 6]`` (rad) defaults to zeros (for models that do not use it)."""
        n_max = max(len(s.capsules) for s in scenes)
        caps = torch.zeros(len(scenes), n_max, 7)
        mask = torch.zeros(len(scenes), n_max, dtype=torch.bool)
        for i, s in enumerate(scenes):
            caps[i, : len(s.capsules)] = torch.as_tensor(s.capsules, dtype=torch.float32)
            mask[i, : len(s.capsules)] = True
        qg = np.zeros((len(scenes), 6)) if q_goal is None else np.asarray(q_goal, float)
        return cls(
            q_start=torch.as_tensor(np.stack([s.q_start for s in scenes]), dtype=torch.float32),
            goal_pose9=torch.as_tensor(
                np.stack([s.goal_pose9 for s in scenes]), dtype=torch.float32
            ),
            capsules=caps,
            capsule_mask=mask,
            q_goal=torch.as_tensor(qg, dtype=torch.float32).reshape(len(scenes), 6),
        )

    @classmethod
    def from_batch(cls, batch: dict[str, torch.Tensor]) -> Condition:
        return cls(
            q_start=batch["q_start"],
            goal_pose9=batch["goal_pose9"],
            capsules=batch["capsules"],
            capsule_mask=batch["capsule_mask"],
            q_goal=batch["q_goal"],
        )


@dataclasses.dataclass
class SampleResult:
    """``trajectories [S, n, T, 6]`` (rad); optionally the clean-estimate chain
    ``x0_chain [steps, S, n, T, 6]`` (rad) at ``timesteps``."""

    trajectories: torch.Tensor
    x0_chain: torch.Tensor | None
    timesteps: list[int]


class ConstraintCost:
    """``C`` of the paper's guided mean for candidates laid out like a condition ``cond``
    (``B`` rows, each with its own scene's capsules): the collision model's environment +
    self + table cost summed over the horizon, ``q [B, T, 6]`` rad -> ``[B]`` m^2."""

    def __init__(self, collision: CollisionModel, cond: Condition) -> None:
        self.collision = collision
        self.capsules = cond.capsules[:, None]
        self.mask = cond.capsule_mask[:, None]

    def __call__(self, q: torch.Tensor) -> torch.Tensor:
        return self.collision.cost(q, self.capsules, self.mask).sum(-1)

    def subset(self, rows: torch.Tensor) -> ConstraintCost:
        """The same cost for the candidate rows ``rows [B']`` only."""
        out = ConstraintCost.__new__(ConstraintCost)
        out.collision = self.collision
        out.capsules, out.mask = self.capsules[rows], self.mask[rows]
        return out


def constraint_cost(collision: CollisionModel, cond: Condition) -> ConstraintCost:
    """:class:`ConstraintCost` for candidates laid out like ``cond``."""
    return ConstraintCost(collision, cond)


def guidance_eta(cfg: GuidanceConfig, k: int, steps: int) -> float:
    """``eta_k = scale * (1 - k / K) ** power`` (``k = K - 1`` noisiest, 0 cleanest)."""
    return cfg.scale * (1.0 - k / steps) ** cfg.power


def guide_step(
    x: torch.Tensor,
    cost: CostFn,
    decode: Callable[[torch.Tensor], torch.Tensor],
    eta: float,
    max_grad_norm: float,
    stats: dict[str, float] | None = None,
    fixed_goal: bool = False,
) -> torch.Tensor:
    """One guidance update ``x - eta * grad_x C(decode(x))`` on network-space ``x [B, T, 6]``
    (``decode`` maps it to rad); the gradient is clipped per trajectory to
    ``max_grad_norm``; waypoint 0 (and the last one with ``fixed_goal``) is not moved.
    ``stats["guidance_s"]`` accumulates the wall time spent here (when given)."""
    if eta <= 0:
        return x
    t0 = time.perf_counter() if stats is not None else 0.0
    with torch.enable_grad():
        xg = x.detach().requires_grad_(True)
        c = cost(decode(xg))
        (grad,) = torch.autograd.grad(c.sum(), xg)
    grad = grad.clone()
    grad[:, 0] = 0
    if fixed_goal:
        grad[:, -1] = 0
    if max_grad_norm > 0:
        norm = grad.flatten(1).norm(dim=1).clamp_min(1e-12)
        grad = grad * (max_grad_norm / norm).clamp(max=1.0)[:, None, None]
    out = x - eta * grad
    if stats is not None:
        if out.is_cuda:
            torch.cuda.synchronize()
        stats["guidance_s"] = stats.get("guidance_s", 0.0) + time.perf_counter() - t0
    return out


_SINE_BASES: dict[tuple[int, int, str, torch.dtype], torch.Tensor] = {}


def _sine_projector(horizon: int, modes: int, device, dtype) -> torch.Tensor:
    """``P = S S^T [T-2, T-2]``: orthogonal projection of the interior waypoints onto the
    lowest ``modes`` sine modes ``sin(pi k j / (T-1))`` (DST-I; every mode is 0 at both
    ends)."""
    key = (horizon, modes, str(device), dtype)
    if key not in _SINE_BASES:
        j = torch.arange(1, horizon - 1, dtype=torch.float64)
        k = torch.arange(1, modes + 1, dtype=torch.float64)
        basis = torch.sin(math.pi * j[:, None] * k[None, :] / (horizon - 1))
        basis = basis * math.sqrt(2.0 / (horizon - 1))  # orthonormal columns
        _SINE_BASES[key] = (basis @ basis.T).to(device, dtype)
    return _SINE_BASES[key]


def smoothing_projection(q: torch.Tensor, modes: int) -> torch.Tensor:
    """Low-pass copy of ``q [B, T, 6]`` (rad): the deviation of each trajectory from the
    joint line between its own first and last waypoints keeps only its lowest ``modes``
    sine modes. Both ends are kept exactly; ``modes >= T - 2`` (or 0) returns ``q``
    unchanged. Removes the high-frequency residue of few-step sampling, which dominates
    jerk (mode k adds jerk ~ (k pi / ((T-1) dt))^3 times its amplitude)."""
    if q.ndim != 3 or q.shape[-1] != 6:
        raise ValueError(f"q must be [batch, horizon, 6], got {tuple(q.shape)}")
    T = q.shape[1]
    if modes <= 0 or modes >= T - 2:
        return q
    line = straight_line(q[:, 0], q[:, -1], T)
    dev = q[:, 1:-1] - line[:, 1:-1]  # [B, T-2, 6]
    proj = _sine_projector(T, modes, q.device, q.dtype)
    out = q.clone()
    out[:, 1:-1] = line[:, 1:-1] + torch.einsum("ij,bjd->bid", proj, dev)
    return out


class TrajectorySpace:
    """The network space of ``B = S * n`` candidates: conversion to rad, the imposed ends
    (waypoint 0 = q_start; the last = q_goal when ``inpaint_goal``) and the joint-limit
    projection, for a repeated condition ``rep`` and horizon ``T``."""

    def __init__(
        self,
        normalizer: FeatureNormalizer,
        rep: Condition,
        horizon: int,
        inpaint_goal: bool,
        smooth_modes: int = 0,
    ) -> None:
        self.normalizer, self.rep, self.inpaint_goal = normalizer, rep, inpaint_goal
        self.smooth_modes = smooth_modes
        line = straight_line(rep.q_start, rep.q_goal, horizon)
        self.ref = normalizer.encode(line, rep.q_start, rep.q_goal)  # [B, T, 6]

    def decode(self, x: torch.Tensor) -> torch.Tensor:
        return self.normalizer.decode(x, self.rep.q_start, self.rep.q_goal)

    def encode(self, q: torch.Tensor) -> torch.Tensor:
        return self.normalizer.encode(q, self.rep.q_start, self.rep.q_goal)

    def impose(self, x: torch.Tensor) -> torch.Tensor:
        """Set the fixed waypoints (in place) and return ``x``."""
        x[:, 0] = self.ref[:, 0]
        if self.inpaint_goal:
            x[:, -1] = self.ref[:, -1]
        return x

    def smooth(self, x: torch.Tensor) -> torch.Tensor:
        """The smoothing projection (:func:`smoothing_projection`, ``smooth_modes`` sine
        modes; identity when 0) in network space."""
        if self.smooth_modes <= 0:
            return x
        return self.encode(smoothing_projection(self.decode(x), self.smooth_modes))

    def clamp(self, x: torch.Tensor) -> torch.Tensor:
        """Project onto the joint limits [-pi, pi] (in rad) and return network space."""
        return self.encode(self.decode(x).clamp(-math.pi, math.pi))

    def guide(
        self,
        x: torch.Tensor,
        cost: CostFn,
        eta: float,
        cfg: GuidanceConfig,
        stats: dict[str, float] | None,
    ) -> torch.Tensor:
        return guide_step(
            x, cost, self.decode, eta, cfg.max_grad_norm, stats, fixed_goal=self.inpaint_goal
        )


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
    inpaint_goal: bool,
    smooth_modes: int = 0,
) -> tuple[Condition, TrajectorySpace, torch.Tensor]:
    """Repeated condition, its trajectory space and N(0, I) noise with the ends imposed,
    ``x [S * n, T, 6]``."""
    rep = cond.repeat(n)
    space = TrajectorySpace(normalizer, rep, horizon, inpaint_goal, smooth_modes)
    x = torch.randn(rep.scenes, horizon, 6, generator=generator, device=cond.q_start.device)
    return rep, space, space.impose(x)


def _result(
    x: torch.Tensor,
    space: TrajectorySpace,
    scenes: int,
    n: int,
    chain: list[torch.Tensor] | None,
    ks: list[int],
) -> SampleResult:
    """Network-space ``x [S * n, T, 6]`` -> rad ``[S, n, T, 6]`` with the exact ends."""
    q = space.decode(x)
    q[:, 0] = space.rep.q_start
    if space.inpaint_goal:
        q[:, -1] = space.rep.q_goal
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
    inpaint_goal: bool = False,
    smooth_modes: int = 0,
) -> SampleResult:
    """Guided DDPM ancestral sampling, ``K = sched.steps`` steps.

    Per step: eps_hat, mean mu (``meanDiffusion``), guided mean ``mu - eta_k grad C(mu)``,
    then ``q^{k-1} = mu~ + sqrt(beta_k) z`` (``reverseDiffusion``; no noise at the last step);
    q_start is re-imposed every step; the clean estimate is kept within [-pi, pi] before the
    mean is formed, and so is the returned trajectory. With ``smooth_modes`` the clean
    estimate and the returned trajectory are projected onto that many sine modes
    (:func:`smoothing_projection`)."""
    device = cond.q_start.device
    rep, space, x = _initial_noise(
        cond, n, normalizer, horizon, generator, inpaint_goal, smooth_modes
    )
    B = rep.scenes
    chain, ks = [], []
    sched = sched.to(device)
    use_guide = cost is not None and guidance is not None and guidance.scale > 0
    for k in reversed(range(sched.steps)):
        kk = torch.full((B,), k, device=device, dtype=torch.long)
        eps = eps_fn(x, kk, rep)
        if return_chain:
            chain.append(space.decode(predict_x0(sched, x, kk, eps)))
            ks.append(k)
        # meanDiffusion, written through the clean estimate so that it can be kept within
        # the joint limits (identical to the eps form while the clamp is inactive; at the
        # noisiest steps 1/sqrt(alpha_bar_k) makes the unclamped estimate explode)
        x0 = space.clamp(space.smooth(space.impose(predict_x0(sched, x, kk, eps))))
        mu = posterior_mean(sched, x, kk, _eps_from_x0(sched, x, kk, x0))
        if use_guide and (guidance.last_steps < 0 or k < guidance.last_steps):
            mu = space.guide(mu, cost, guidance_eta(guidance, k, sched.steps), guidance, stats)
        if k > 0:
            z = torch.randn(mu.shape, generator=generator, device=device)
            mu = mu + sched.betas[k].to(mu.dtype).sqrt() * z
        else:  # the returned trajectory stays within the joint limits
            mu = space.clamp(space.smooth(space.impose(mu)))
        x = space.impose(mu)
    return _result(x, space, cond.scenes, n, chain if return_chain else None, ks)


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
    inpaint_goal: bool = False,
    smooth_modes: int = 0,
) -> SampleResult:
    """Few-step consistency sampling (the paper's Algorithm 2), ``timesteps`` decreasing
    from the noisiest (``K - 1``) to 0.

    Per step m: clean estimate ``f_theta(q^{k_m}, k_m)`` (``consistencyFunction``), impose
    q_start, one guidance step on the estimate (``eta_m`` from ``guidance`` with ``k_m``),
    impose q_start, the smoothing projection (``smooth_modes`` sine modes; none when 0),
    clamp joints to [-pi, pi], and unless last re-noise to ``k_{m+1}``."""
    ks = list(timesteps)
    if not ks or any(a <= b for a, b in zip(ks[:-1], ks[1:])) or ks[-1] < 0:
        raise ValueError(f"timesteps must be strictly decreasing and >= 0, got {ks}")
    if ks[0] >= sched.steps:
        raise ValueError(f"timesteps must be < diffusion steps {sched.steps}, got {ks[0]}")
    device = cond.q_start.device
    rep, space, x = _initial_noise(
        cond, n, normalizer, horizon, generator, inpaint_goal, smooth_modes
    )
    B = rep.scenes
    sched = sched.to(device)
    use_guide = cost is not None and guidance is not None and guidance.scale > 0
    chain = []
    x0 = x
    for m, k in enumerate(ks):
        kk = torch.full((B,), k, device=device, dtype=torch.long)
        x0 = space.impose(predict_x0(sched, x, kk, eps_fn(x, kk, rep)))
        if use_guide and (guidance.last_steps < 0 or m >= len(ks) - guidance.last_steps):
            x0 = space.guide(x0, cost, guidance_eta(guidance, k, sched.steps), guidance, stats)
        x0 = space.impose(space.clamp(space.smooth(space.impose(x0))))
        if return_chain:
            chain.append(space.decode(x0))
        if m < len(ks) - 1:
            nxt = torch.full((B,), ks[m + 1], device=device, dtype=torch.long)
            z = torch.randn(x0.shape, generator=generator, device=device)
            x = space.impose(renoise(sched, x0, nxt, z))
    return _result(x0, space, cond.scenes, n, chain if return_chain else None, ks)


@torch.no_grad()
def ddim_sample(
    eps_fn: EpsFn,
    normalizer: FeatureNormalizer,
    sched: NoiseSchedule,
    cond: Condition,
    n: int,
    horizon: int,
    generator: torch.Generator | None = None,
    inpaint_goal: bool = False,
) -> SampleResult:
    """Deterministic DDIM (eta = 0) through every timestep: the probability-flow path whose
    endpoint the consistency function is distilled to reproduce (Algorithm 1's teacher jump
    ``teacherGuidedState`` with n = 1, repeated). No guidance; for tests and analysis."""
    rep, space, x = _initial_noise(cond, n, normalizer, horizon, generator, inpaint_goal)
    sched = sched.to(x.device)
    for k in reversed(range(sched.steps)):
        kk = torch.full((rep.scenes,), k, device=x.device, dtype=torch.long)
        eps = eps_fn(x, kk, rep)
        x0 = predict_x0(sched, x, kk, eps)
        x = space.impose(renoise(sched, x0, kk - 1, eps) if k > 0 else x0)
    return _result(space.clamp(x), space, cond.scenes, n, None, [])
