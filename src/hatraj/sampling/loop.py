"""The one sampling loop, and the samplers built on it (keyword-only arguments).

:func:`sample_loop` draws ``n`` candidates per scene of a :class:`Condition` with any
:mod:`~hatraj.sampling.steps` object: noise ``N(0, I)`` with the ends imposed, then per
step the network's noise prediction and the step. :func:`sample` runs a trained
LightningModule (DDPM for :class:`DiffusionModel`, Algorithm 2 for
:class:`ConsistencyModel`). Shapes: ``trajectories [S, n, T, 6]`` rad out; the loop works
on network-space ``x [S * n, T, 6]``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from hatraj.core.config import GuidanceConfig
from hatraj.learning.condition import Condition, EpsFn
from hatraj.learning.consistency import ConsistencyModel
from hatraj.learning.datamodule import FeatureNormalizer
from hatraj.learning.ddpm import DiffusionModel, eval_mode
from hatraj.learning.diffusion import NoiseSchedule, renoise
from hatraj.sampling.guidance import CostFn, Guide
from hatraj.sampling.projections import TrajectorySpace
from hatraj.sampling.steps import ConsistencyStep, DDIMStep, DDPMStep, SamplerStep

__all__ = [
    "SampleResult",
    "consistency_sample",
    "ddim_sample",
    "ddpm_sample",
    "sample",
    "sample_loop",
]


@dataclasses.dataclass
class SampleResult:
    """``trajectories [S, n, T, 6]`` (rad); optionally the clean-estimate chain
    ``x0_chain [steps, S, n, T, 6]`` (rad) at ``timesteps``."""

    trajectories: torch.Tensor
    x0_chain: torch.Tensor | None
    timesteps: list[int]


@torch.no_grad()
def sample_loop(
    step: SamplerStep,
    *,
    eps_fn: EpsFn,
    normalizer: FeatureNormalizer,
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
    init: torch.Tensor | None = None,
    limits: tuple[np.ndarray, np.ndarray] | None = None,
) -> SampleResult:
    """``n`` candidates per scene of ``cond`` with ``step``: ``trajectories [S, n, T, 6]``.

    ``init [S, T, 6]`` (rad): start from a given trajectory per scene noised to the step's
    first timestep instead of from pure noise (SDEdit; a warm start from a previous plan).

    Hooks: the ends (waypoint 0 = q_start; the last = q_goal with ``inpaint_goal``) and,
    inside the steps, the clamp onto ``limits`` (``(lower [6], upper [6])`` rad; none when
    None), the smoothing projection (``smooth_modes``
    sine modes; none when 0) and guidance by ``cost`` with ``guidance`` (none when either
    is None). ``stats["guidance_s"]`` accumulates the guidance time; ``return_chain``
    keeps each step's clean estimate ``x0_hat`` (rad)."""
    device = cond.q_start.device
    rep = cond.repeat(n)
    space = TrajectorySpace(normalizer, rep, horizon, inpaint_goal, smooth_modes, limits)
    z = torch.randn(rep.scenes, horizon, 6, generator=generator, device=device)
    if init is None:
        x = space.impose(z)
    else:
        if init.shape != (cond.scenes, horizon, 6):
            raise ValueError(f"init must be [S, T, 6] = {[cond.scenes, horizon, 6]}")
        x0 = space.encode(init.to(device, z.dtype).repeat_interleave(n, 0))
        k0 = torch.full((rep.scenes,), step.timesteps[0], device=device, dtype=torch.long)
        x = space.impose(renoise(step.schedule, x0, k0, z))
    guide = Guide(
        cost, guidance, space.decode, step.schedule.steps, len(step.timesteps), inpaint_goal, stats
    )
    chain = []
    for m, k in enumerate(step.timesteps):
        kk = torch.full((rep.scenes,), k, device=device, dtype=torch.long)
        x, x0_hat = step(m, x, eps_fn(x, kk, rep), space, guide, generator)
        if return_chain:
            chain.append(space.decode(x0_hat))
    q = space.decode(x)
    q[:, 0] = rep.q_start  # bit-exact ends
    if inpaint_goal:
        q[:, -1] = rep.q_goal
    S, T = cond.scenes, q.shape[1]
    out_chain = torch.stack(chain).reshape(len(chain), S, n, T, 6) if chain else None
    return SampleResult(q.reshape(S, n, T, 6), out_chain, list(step.timesteps))


def ddpm_sample(*, eps_fn: EpsFn, schedule: NoiseSchedule, cond: Condition, **kw) -> SampleResult:
    """Guided DDPM ancestral sampling through all ``schedule.steps`` steps (:class:`DDPMStep`);
    the other keywords are :func:`sample_loop`'s."""
    return sample_loop(DDPMStep(schedule.to(cond.q_start.device)), eps_fn=eps_fn, cond=cond, **kw)


def consistency_sample(
    *,
    eps_fn: EpsFn,
    schedule: NoiseSchedule,
    cond: Condition,
    timesteps: tuple[int, ...],
    **kw,
) -> SampleResult:
    """Few-step consistency sampling (Algorithm 2, :class:`ConsistencyStep`) at
    ``timesteps`` (strictly decreasing, < ``schedule.steps``); the other keywords are
    :func:`sample_loop`'s."""
    step = ConsistencyStep(schedule.to(cond.q_start.device), timesteps)
    return sample_loop(step, eps_fn=eps_fn, cond=cond, **kw)


def ddim_sample(*, eps_fn: EpsFn, schedule: NoiseSchedule, cond: Condition, **kw) -> SampleResult:
    """Deterministic DDIM through every timestep (:class:`DDIMStep`), unguided; the other
    keywords are :func:`sample_loop`'s."""
    return sample_loop(DDIMStep(schedule.to(cond.q_start.device)), eps_fn=eps_fn, cond=cond, **kw)


@torch.no_grad()
def sample(
    model: DiffusionModel | ConsistencyModel,
    cond: Condition,
    n: int,
    *,
    cost: CostFn | None = None,
    guidance: GuidanceConfig | None = None,
    generator: torch.Generator | None = None,
    return_chain: bool = False,
    stats: dict[str, float] | None = None,
    smooth_modes: int = 0,
    timesteps: tuple[int, ...] | None = None,
    precision: str = "32-true",
    init: torch.Tensor | None = None,
) -> SampleResult:
    """``n`` candidates per scene from a trained model, in eval mode on its device:
    guided DDPM for a :class:`DiffusionModel`, Algorithm 2 with the student at
    ``timesteps`` (default ``distill.sample_timesteps``) for a :class:`ConsistencyModel`.
    ``precision="bf16-mixed"`` runs the network under bfloat16 autocast (its output, the
    steps, guidance and projections stay float32). ``init``: as :func:`sample_loop`'s; the
    clamp is onto the model's robot's joint limits.
    ``trajectories [S, n, T, 6]`` rad."""
    if isinstance(model, ConsistencyModel):
        step: SamplerStep = ConsistencyStep(
            model.sched.to(model.device), timesteps or model.cfg.sample_timesteps
        )
    elif isinstance(model, DiffusionModel):
        if timesteps is not None:
            raise ValueError("timesteps apply to a ConsistencyModel; DDPM uses every step")
        step = DDPMStep(model.sched.to(model.device))
    else:
        raise TypeError(f"model must be a DiffusionModel or ConsistencyModel, got {type(model)}")
    if precision not in ("32-true", "bf16-mixed"):
        raise ValueError(f"precision must be '32-true' or 'bf16-mixed', got {precision!r}")
    eps_fn: EpsFn = model.predict_eps
    if precision == "bf16-mixed":
        device_type = model.device.type

        def eps_fn(x: torch.Tensor, k: torch.Tensor, c: Condition) -> torch.Tensor:
            with torch.autocast(device_type, dtype=torch.bfloat16):
                return model.predict_eps(x, k, c).float()

    with eval_mode(model):
        return sample_loop(
            step,
            eps_fn=eps_fn,
            normalizer=model.normalizer,
            cond=cond.to(model.device),
            n=n,
            horizon=model.horizon,
            cost=cost,
            guidance=guidance,
            generator=generator,
            return_chain=return_chain,
            stats=stats,
            inpaint_goal=model.inpaint_goal,
            smooth_modes=smooth_modes,
            init=init,
            limits=(model.chain.lower, model.chain.upper),
        )
