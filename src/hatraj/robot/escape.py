"""Out of a start inside the clearance margin: a short straight move that never closes in.

A start may be collision-free but closer than ``collision.clearance`` to the table, the robot
itself or a person (a robot braked near the table, a person who stepped close). OMPL's
states must be strictly valid, so the classical planner cannot start there; MoveIt fixes
such a start by moving to a nearby valid state first. Here the move is a straight joint
segment from the start whose dense mesh verdict accepts it: along it the clearance never
decreases (``collision.margin_slack``) until it is left, and it is never re-entered
(:meth:`hatraj.robot.collision.CollisionModel.trajectories_verdict`). Directions: the
descent of the guidance cost ``C(q)`` first (away from every close pair at once), then
random ones; step lengths in increasing order (the shortest way out first).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from hatraj.robot.collision import CollisionModel
from hatraj.robot.ur5 import DOF

__all__ = ["margin_escape"]


def _descent(collision: CollisionModel, q: np.ndarray, obstacles: np.ndarray | None) -> np.ndarray:
    """``-grad C(q)`` at ``q [6]`` scaled to a largest joint component of 1 (zeros where the
    cost is flat: nothing within ``collision.cost_margin``)."""
    qt = torch.as_tensor(q, dtype=torch.float64)[None].requires_grad_(True)
    obs = None
    if obstacles is not None and len(obstacles):
        obs = torch.as_tensor(np.asarray(obstacles, float), dtype=torch.float64)
    cost = collision.cost(qt, obs).sum()
    if not cost.requires_grad:
        return np.zeros(DOF)
    (g,) = torch.autograd.grad(cost, qt)
    g = -g[0].numpy()
    top = float(np.abs(g).max())
    return g / top if top > 0 else np.zeros(DOF)


def margin_escape(
    collision: CollisionModel,
    q: np.ndarray,
    obstacles: np.ndarray | None,
    steps: Sequence[float],
    directions: int,
    rng: np.random.Generator,
) -> np.ndarray | None:
    """A way out of the margin from ``q [6]`` (rad): ``[2, 6]`` (``q``, then a strictly valid
    configuration), the straight move between them accepted by the strict path verdict;
    ``q [1, 6]`` when ``q`` is strictly valid already; None when no tried move works (or
    ``q`` is in contact). ``steps``: largest joint moves tried (rad), ``directions``:
    random directions per step after the cost's descent."""
    q = np.asarray(q, float)
    if collision.is_valid(q, obstacles):
        return q[None]
    dirs = [_descent(collision, q, obstacles)]
    rand = rng.normal(size=(directions, DOF))
    dirs += list(rand / np.abs(rand).max(axis=1, keepdims=True))
    dirs = [d for d in dirs if np.abs(d).max() > 0]
    lo, hi = collision.lower, collision.upper
    for step in sorted(float(s) for s in steps):
        for d in dirs:
            end = np.clip(q + step * d, lo, hi)
            path = np.stack([q, end])
            if collision.trajectories_verdict(path[None], obstacles)[0] < 0:
                return path
    return None
