"""Constraint guidance (the paper's guided mean ``mu~ = mu - eta_k grad C(mu)``): the cost
``C`` for a batch of candidates, the step size schedule ``eta_k`` and one guidance update,
and :class:`Guide`, the hook the sampling loop calls at each step.

The gradient may be taken in a smoothness metric (``guidance.metric``): CHOMP's covariant
gradient ``A^-1 grad C``, ``A = K^T K`` with ``K`` the finite-difference velocity (or
acceleration) operator over the free waypoints, the fixed ends as boundary. The plain
gradient of a collision hinge is a spike at the few waypoints near contact; ``A^-1`` spreads
it into a smooth bump, so guidance bends a path instead of denting it (the paper's
``euclidean`` gradient is ``A = I``). The covariant direction keeps the plain gradient's norm.

Shapes: candidates ``q [B, T, 6]`` rad (``B = S * n``); network-space ``x [B, T, 6]``.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import torch

from hatraj.core.config import GuidanceConfig
from hatraj.learning.condition import Condition
from hatraj.robot.collision import CollisionModel

__all__ = [
    "ConstraintCost",
    "CostFn",
    "Guide",
    "constraint_cost",
    "covariant_gradient",
    "guidance_eta",
    "guide_step",
    "metric_inverse",
]

CostFn = Callable[[torch.Tensor], torch.Tensor]  # q [B, T, 6] rad -> cost [B]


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


_METRICS: dict[tuple[int, str, bool, str, torch.dtype], torch.Tensor] = {}


def metric_inverse(
    horizon: int, metric: str, fixed_goal: bool, device=None, dtype=torch.float32
) -> torch.Tensor:
    """``A^-1 [F, F]`` over the ``F`` free waypoints (1 .. T-2 with ``fixed_goal``, else
    1 .. T-1): ``A = K^T K``, ``K`` the first (``velocity``) or second (``acceleration``)
    finite difference of the whole trajectory with the fixed waypoints held at zero (a free
    last waypoint is anchored by a virtual one at T, else a ramp would cost no
    acceleration), scaled so that its largest eigenvalue is 1 (cached per shape)."""
    if metric not in ("velocity", "acceleration"):
        raise ValueError(f"metric must be 'velocity' or 'acceleration', got {metric!r}")
    key = (horizon, metric, fixed_goal, str(device), dtype)
    if key not in _METRICS:
        T = horizon
        free = torch.arange(1, T - 1 if fixed_goal else T)
        n = T if fixed_goal else T + 1
        D = torch.diff(torch.eye(n, dtype=torch.float64), dim=0)  # [n-1, n] velocity
        if metric == "acceleration":
            D = torch.diff(D, dim=0)  # [T-2, T]
        K = D[:, free]
        inv = torch.linalg.inv(K.T @ K)
        inv = inv / torch.linalg.eigvalsh(inv).max()
        _METRICS[key] = inv.to(device=device, dtype=dtype)
    return _METRICS[key]


def covariant_gradient(grad: torch.Tensor, metric: str, fixed_goal: bool) -> torch.Tensor:
    """``grad [B, T, 6]`` (waypoint 0, and the last with ``fixed_goal``, ignored and returned
    as 0) in the smoothness ``metric``: ``A^-1 grad`` over the free waypoints, rescaled to the
    plain gradient's norm per trajectory; ``euclidean`` returns ``grad`` unchanged."""
    if metric == "euclidean":
        return grad
    if grad.ndim != 3:
        raise ValueError(f"grad must be [batch, horizon, dof], got {tuple(grad.shape)}")
    T = grad.shape[1]
    end = T - 1 if fixed_goal else T
    g = grad[:, 1:end]
    inv = metric_inverse(T, metric, fixed_goal, grad.device, grad.dtype)
    smooth = torch.einsum("ij,bjd->bid", inv, g)
    norm = g.flatten(1).norm(dim=1)
    scale = norm / smooth.flatten(1).norm(dim=1).clamp_min(1e-30)
    out = torch.zeros_like(grad)
    out[:, 1:end] = smooth * scale[:, None, None]
    return out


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
    metric: str = "euclidean",
) -> torch.Tensor:
    """One guidance update ``x - eta * grad_x C(decode(x))`` on network-space ``x [B, T, 6]``
    (``decode`` maps it to rad); the gradient is taken in ``metric``
    (:func:`covariant_gradient`) and clipped per trajectory to ``max_grad_norm``; waypoint 0
    (and the last one with ``fixed_goal``) is not moved. ``stats["guidance_s"]`` accumulates
    the wall time spent here (when given)."""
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
    grad = covariant_gradient(grad, metric, fixed_goal)
    if max_grad_norm > 0:
        norm = grad.flatten(1).norm(dim=1).clamp_min(1e-12)
        grad = grad * (max_grad_norm / norm).clamp(max=1.0)[:, None, None]
    out = x - eta * grad
    if stats is not None:
        if out.is_cuda:
            torch.cuda.synchronize()
        stats["guidance_s"] = stats.get("guidance_s", 0.0) + time.perf_counter() - t0
    return out


class Guide:
    """The guidance hook of the sampling loop: ``guide(z, k, m)`` applies one
    :func:`guide_step` to ``z`` (the mean for DDPM, the clean estimate for consistency
    sampling) at timestep ``k``, loop step ``m`` of ``n_steps``, with ``eta_k`` of
    :func:`guidance_eta`; only on the last ``guidance.last_steps`` steps (every step when
    -1); the identity without a cost or with ``guidance.scale`` 0."""

    def __init__(
        self,
        cost: CostFn | None,
        cfg: GuidanceConfig | None,
        decode: Callable[[torch.Tensor], torch.Tensor],
        diffusion_steps: int,
        n_steps: int,
        fixed_goal: bool,
        stats: dict[str, float] | None = None,
    ) -> None:
        self.cost, self.cfg, self.decode = cost, cfg, decode
        self.diffusion_steps, self.n_steps = diffusion_steps, n_steps
        self.fixed_goal, self.stats = fixed_goal, stats
        self.active = cost is not None and cfg is not None and cfg.scale > 0

    def applies(self, m: int) -> bool:
        """Whether loop step ``m`` is guided."""
        if not self.active:
            return False
        return self.cfg.last_steps < 0 or m >= self.n_steps - self.cfg.last_steps

    def __call__(self, z: torch.Tensor, k: int, m: int) -> torch.Tensor:
        if not self.applies(m):
            return z
        eta = guidance_eta(self.cfg, k, self.diffusion_steps)
        return guide_step(
            z,
            self.cost,
            self.decode,
            eta,
            self.cfg.max_grad_norm,
            self.stats,
            self.fixed_goal,
            self.cfg.metric,
        )
