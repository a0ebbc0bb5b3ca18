"""Refinement of sampled candidates: a few steps of trajectory optimisation.

As DiffusionSeeder and PRESTO refine diffusion seeds, the planner can take the most promising
candidates (lowest constraint cost) and run L-BFGS on their interior waypoints against the
collision model's cost ``C`` (:func:`hatraj.sampling.constraint_cost`, summed over the
horizon) plus ``refine.smooth_weight`` times the sum of squared second differences and
``refine.jerk_weight`` times the sum of squared third differences; the start
(and, for goal-inpainted trajectories, the goal) waypoint stays fixed and the joints stay
within the robot's limits. With ``refine.modes`` K > 0 the variables are not the waypoints but the
coefficients of a correction made of the lowest K sine modes (zero at both ends; plus a
linear ramp carrying the last waypoint's correction when the goal is free), so a collision
gradient acting on a few waypoints moves a smooth stretch of the path instead of raising a
kink (the covariant-gradient idea of CHOMP, truncated). Shapes: ``q [B, T, 6]`` rad.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
import torch

from hatraj.core.config import RefineConfig
from hatraj.learning.sine_modes import sine_basis
from hatraj.sampling import CostFn

__all__ = ["refine_trajectories", "second_difference_cost", "third_difference_cost", "upsample"]


def second_difference_cost(q: torch.Tensor) -> torch.Tensor:
    """``sum_t ||q_{t+1} - 2 q_t + q_{t-1}||^2`` per trajectory ``[B]`` (rad^2)."""
    d2 = q[:, 2:] - 2 * q[:, 1:-1] + q[:, :-2]
    return (d2 * d2).sum((1, 2))


def third_difference_cost(q: torch.Tensor) -> torch.Tensor:
    """``sum_t ||q_{t+2} - 3 q_{t+1} + 3 q_t - q_{t-1}||^2`` per trajectory ``[B]`` (rad^2):
    the squared jerk times ``dt^6``, summed."""
    d3 = q[:, 3:] - 3 * q[:, 2:-1] + 3 * q[:, 1:-2] - q[:, :-3]
    return (d3 * d3).sum((1, 2))


def upsample(q: torch.Tensor, factor: int) -> torch.Tensor:
    """``q [B, T, 6]`` with ``factor - 1`` evenly spaced configurations inserted on every
    segment: ``[B, (T - 1) * factor + 1, 6]`` (the cost then sees the segments, not only
    the waypoints: a thin obstacle can lie between two valid waypoints)."""
    if factor <= 1:
        return q
    s = torch.arange(factor, device=q.device, dtype=q.dtype) / factor
    seg = q[:, :-1, None] + s[None, None, :, None] * (q[:, 1:, None] - q[:, :-1, None])
    return torch.cat([seg.reshape(q.shape[0], -1, q.shape[2]), q[:, -1:]], dim=1)


class _DeadlineError(Exception):
    """Raised inside the L-BFGS closure when the anytime call's deadline came."""


def refine_trajectories(
    q: torch.Tensor,
    cost: CostFn,
    cfg: RefineConfig,
    fixed_goal: bool = True,
    *,
    iterations: int | None = None,
    stop: Callable[[], bool] | None = None,
    patience: int = 0,
    min_improvement: float = 0.0,
    eval_s: list[float] | None = None,
    limits: tuple[np.ndarray, np.ndarray] | None = None,
) -> torch.Tensor:
    """Refined copies of ``q [B, T, 6]`` (rad): at most ``cfg.iterations`` L-BFGS iterations
    (initial step ``cfg.lr``, strong-Wolfe line search) on
    ``C(upsample(q, cfg.upsample)) + smooth_weight * second_difference_cost(q)
    + jerk_weight * third_difference_cost(q)``; waypoint 0
    (and the last one with ``fixed_goal``) fixed, joints clamped to ``limits`` (``(lower [6],
    upper [6])`` rad, the robot's joint limits; no clamp when None). The free
    variables are the interior waypoints (``cfg.modes`` 0, or ``>= T - 2``) or the
    coefficients of a correction in the lowest ``cfg.modes`` sine modes.

    Anytime use (the planner's deadline): ``iterations`` overrides ``cfg.iterations``; with
    ``stop`` (a deadline test) or ``patience`` the iterations run one at a time, ending when
    ``stop()`` is true or after ``patience`` iterations whose total objective fell by less
    than ``min_improvement`` (relative) below the best so far; ``stop`` is also tested before
    each cost evaluation of a line search, and an iteration it interrupts is undone. Without
    them, one L-BFGS call of all the iterations (the same iterates). ``eval_s``: the wall
    time (s) of each completed cost evaluation is appended to it (the planner's estimate of
    what one iteration costs)."""
    if q.ndim != 3 or q.shape[-1] != 6:
        raise ValueError(f"q must be [batch, horizon, 6], got {tuple(q.shape)}")
    n_iter = cfg.iterations if iterations is None else int(iterations)
    if n_iter == 0 or len(q) == 0:
        return q.clone()
    T = q.shape[1]
    base = q.detach()
    bounds = None
    if limits is not None:
        bounds = [torch.as_tensor(np.asarray(b), dtype=q.dtype, device=q.device) for b in limits]

    def clamp(x: torch.Tensor) -> torch.Tensor:
        return x if bounds is None else torch.clamp(x, *bounds)

    if 0 < cfg.modes < T - 2:
        basis = sine_basis(T, cfg.modes, q.device, q.dtype)  # [T-2, K]
        ramp = torch.linspace(0.0, 1.0, T, device=q.device, dtype=q.dtype)[:, None]
        coef = torch.zeros(len(q), cfg.modes, 6, device=q.device, dtype=q.dtype)
        end = torch.zeros(len(q), 1, 6, device=q.device, dtype=q.dtype)
        variables = [coef.requires_grad_(True)]
        if not fixed_goal:
            variables.append(end.requires_grad_(True))

        def compose() -> torch.Tensor:
            inner = torch.einsum("jk,bkd->bjd", basis, coef)
            corr = torch.cat([torch.zeros_like(end), inner, torch.zeros_like(end)], dim=1)
            if not fixed_goal:
                corr = corr + ramp * end
            full = base + corr
            return torch.cat([base[:, :1], clamp(full[:, 1:])], dim=1)

    else:
        last = T - 1 if fixed_goal else T
        head, tail = base[:, :1], base[:, last:]
        inner_wp = base[:, 1:last].clone().requires_grad_(True)
        variables = [inner_wp]

        def compose() -> torch.Tensor:
            return torch.cat([head, clamp(inner_wp), tail], dim=1)

    # L-BFGS with a strong-Wolfe line search: the objective never goes up, whatever the
    # scale of C's gradient (Adam's per-coordinate normalisation turns tiny gradients into
    # full-size random steps and roughens smooth inputs)
    stepwise = stop is not None or patience > 0
    opt = torch.optim.LBFGS(
        variables, lr=cfg.lr, max_iter=1 if stepwise else n_iter, line_search_fn="strong_wolfe"
    )

    def closure() -> torch.Tensor:
        if stop is not None and stop():  # mid line search: abandon the step (see below)
            raise _DeadlineError
        t0 = time.perf_counter()
        opt.zero_grad(set_to_none=True)
        full = compose()
        loss = cost(upsample(full, cfg.upsample))
        loss = loss + cfg.smooth_weight * second_difference_cost(full)
        if cfg.jerk_weight > 0:
            loss = loss + cfg.jerk_weight * third_difference_cost(full)
        loss = loss.sum()
        loss.backward()
        if eval_s is not None:
            eval_s.append(time.perf_counter() - t0)
        return loss

    with torch.enable_grad():
        if not stepwise:
            opt.step(closure)
        else:
            # one strong-Wolfe step may evaluate the cost up to 25 times: the deadline is
            # tested before every evaluation, and a step it interrupts is undone (the
            # variables as after the last whole step), so a call overruns its deadline by
            # one cost evaluation at most, not by a whole line search
            best, stale = math.inf, 0
            for _ in range(n_iter):
                kept = [v.detach().clone() for v in variables]
                try:
                    loss = float(opt.step(closure).detach())
                except _DeadlineError:
                    with torch.no_grad():
                        for v, k in zip(variables, kept):
                            v.copy_(k)
                    break
                if loss < best * (1.0 - min_improvement) or best == math.inf:
                    best, stale = min(best, loss), 0
                else:
                    stale += 1
                if (patience > 0 and stale >= patience) or (stop is not None and stop()):
                    break
    with torch.no_grad():
        return compose().detach()
