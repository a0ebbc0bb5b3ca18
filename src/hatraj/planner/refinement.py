"""Refinement of sampled candidates: a few steps of trajectory optimisation.

As DiffusionSeeder and PRESTO refine diffusion seeds, the planner can take the most promising
candidates (lowest constraint cost) and run L-BFGS on their interior waypoints against the
collision model's cost ``C`` (:func:`hatraj.sampling.constraint_cost`, summed over the
horizon) plus ``refine.smooth_weight`` times the sum of squared second differences; the start
(and, for goal-inpainted trajectories, the goal) waypoint stays fixed and the joints stay
within [-pi, pi]. Shapes: ``q [B, T, 6]`` rad.
"""

from __future__ import annotations

import math

import torch

from hatraj.core.config import RefineConfig
from hatraj.sampling import CostFn

__all__ = ["refine_trajectories", "second_difference_cost", "upsample"]


def second_difference_cost(q: torch.Tensor) -> torch.Tensor:
    """``sum_t ||q_{t+1} - 2 q_t + q_{t-1}||^2`` per trajectory ``[B]`` (rad^2)."""
    d2 = q[:, 2:] - 2 * q[:, 1:-1] + q[:, :-2]
    return (d2 * d2).sum((1, 2))


def upsample(q: torch.Tensor, factor: int) -> torch.Tensor:
    """``q [B, T, 6]`` with ``factor - 1`` evenly spaced configurations inserted on every
    segment: ``[B, (T - 1) * factor + 1, 6]`` (the cost then sees the segments, not only
    the waypoints: a thin obstacle can lie between two valid waypoints)."""
    if factor <= 1:
        return q
    s = torch.arange(factor, device=q.device, dtype=q.dtype) / factor
    seg = q[:, :-1, None] + s[None, None, :, None] * (q[:, 1:, None] - q[:, :-1, None])
    return torch.cat([seg.reshape(q.shape[0], -1, q.shape[2]), q[:, -1:]], dim=1)


def refine_trajectories(
    q: torch.Tensor, cost: CostFn, cfg: RefineConfig, fixed_goal: bool = True
) -> torch.Tensor:
    """Refined copies of ``q [B, T, 6]`` (rad): at most ``cfg.iterations`` L-BFGS iterations
    (initial step ``cfg.lr``, strong-Wolfe line search) on
    ``C(upsample(q, cfg.upsample)) + smooth_weight * second_difference_cost(q)``; waypoint 0
    (and the last one with ``fixed_goal``) fixed, joints clamped to [-pi, pi]."""
    if q.ndim != 3 or q.shape[-1] != 6:
        raise ValueError(f"q must be [batch, horizon, 6], got {tuple(q.shape)}")
    if cfg.iterations == 0 or len(q) == 0:
        return q.clone()
    end = q.shape[1] - 1 if fixed_goal else q.shape[1]
    head, tail = q[:, :1].detach(), q[:, end:].detach()
    inner = q[:, 1:end].detach().clone().requires_grad_(True)
    # L-BFGS with a strong-Wolfe line search: the objective never goes up, whatever the
    # scale of C's gradient (Adam's per-coordinate normalisation turns tiny gradients into
    # full-size random steps and roughens smooth inputs)
    opt = torch.optim.LBFGS(
        [inner], lr=cfg.lr, max_iter=cfg.iterations, line_search_fn="strong_wolfe"
    )

    def closure() -> torch.Tensor:
        opt.zero_grad(set_to_none=True)
        full = torch.cat([head, inner.clamp(-math.pi, math.pi), tail], dim=1)
        loss = cost(upsample(full, cfg.upsample))
        loss = (loss + cfg.smooth_weight * second_difference_cost(full)).sum()
        loss.backward()
        return loss

    with torch.enable_grad():
        opt.step(closure)
    with torch.no_grad():
        inner.clamp_(-math.pi, math.pi)
    return torch.cat([head, inner.detach(), tail], dim=1)
