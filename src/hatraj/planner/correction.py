"""The ``correct`` step of an anytime call: a cheap batched push of grazing candidates out of
the clearance margin.

Most learned candidates that fail do so by a few millimetres (inside ``collision.clearance``
of the human, the table or the robot itself at a handful of waypoints:
``reports/shifted_scenes.md``). A few steps of descent on the squared hinge

    C(q) = sum over pairs relu(m - d)^2      (m = ``correction.margin``)

of the compiled capsule distances (the guidance cost's kernel,
:func:`hatraj.robot.fast_cost.cost_and_gradient`, at the margin ``m``: ``self`` and ``floor``
terms weighted as ``collision.self_weight`` / ``floor_weight``), only at the waypoints whose
capsule lower bound is below ``m``, with its analytic gradient (no autograd), each step
normalised per waypoint so that its largest joint move is ``correction.step_rad``, then
spread ``correction.spread`` times onto the neighbouring waypoints by a (1, 2, 1) / 4 filter
(a waypoint pushed alone leaves a dent whose interpolated segments still graze). The first
and last waypoints (the start and the IK goal) never move. The corrected copies join the
candidates beside the originals (the call checks them like any other), so a correction can
only add a strictly valid candidate, never lose one. :func:`least_colliding` picks which of
the failed candidates are corrected when ``correction.candidates`` caps them.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from hatraj.core.config import CorrectionConfig
from hatraj.robot.collision import CollisionModel
from hatraj.robot.fast_cost import cost_and_gradient

__all__ = ["correct_candidates", "hinge_cost", "least_colliding"]


def hinge_cost(
    collision: CollisionModel, q: np.ndarray, obstacles: np.ndarray | None, margin: float
) -> np.ndarray:
    """``C(q) [M]`` (m^2) of ``q [M, 6]``: the squared hinges ``relu(margin - d)^2`` of the
    compiled capsule distances to ``obstacles [N, 7]``, the robot itself and the table."""
    return cost_and_gradient(collision, q, obstacles, margin=margin)[0]


def least_colliding(
    collision: CollisionModel, q: np.ndarray, obstacles: np.ndarray | None, k: int, margin: float
) -> np.ndarray:
    """Indices of the ``k`` candidates of ``q [B, T, 6]`` with the smallest hinge cost summed
    over their waypoints (the least colliding first; all of them, in order, when ``k`` is -1
    or at least ``B``)."""
    B, T, _ = q.shape
    if k < 0 or k >= B:
        return np.arange(B)
    cost = hinge_cost(collision, q.reshape(-1, 6), obstacles, margin).reshape(B, T).sum(1)
    return np.sort(np.argsort(cost, kind="stable")[:k])


def correct_candidates(
    collision: CollisionModel,
    q: np.ndarray,
    obstacles: np.ndarray | None,
    cfg: CorrectionConfig,
    stop: Callable[[], bool] | None = None,
) -> np.ndarray:
    """Corrected copies ``[B, T, 6]`` (rad) of the candidates ``q [B, T, 6]`` among
    ``obstacles [N, 7]`` (module doc): ``cfg.steps`` steps, fewer when no waypoint is within
    the margin any more or ``stop()`` says the deadline came."""
    q = np.array(q, dtype=float)
    if q.ndim != 3 or q.shape[-1] != 6:
        raise ValueError(f"q must be [batch, horizon, 6], got {list(q.shape)}")
    B, T, _ = q.shape
    for _ in range(cfg.steps):
        if stop is not None and stop():
            break
        flat = q.reshape(-1, 6)
        _, low = collision.fast.lower_bounds(flat, obstacles, fine_below=cfg.margin)
        active = (low < cfg.margin).reshape(B, T)
        active[:, 0] = active[:, -1] = False
        if not active.any():
            break
        rows = np.nonzero(active.reshape(-1))[0]
        grad = np.zeros((B * T, 6))
        grad[rows] = cost_and_gradient(collision, flat[rows], obstacles, margin=cfg.margin)[1]
        grad = grad.reshape(B, T, 6)
        peak = np.abs(grad).max(axis=2, keepdims=True)  # per waypoint
        step = np.divide(grad, peak, out=np.zeros_like(grad), where=peak > 0)
        for _ in range(cfg.spread):  # onto the neighbours: a bend, not a dent between them
            step[:, 1:-1] = 0.25 * step[:, :-2] + 0.5 * step[:, 1:-1] + 0.25 * step[:, 2:]
        q -= cfg.step_rad * step
    return q
