"""Out of a start inside a margin: a short straight move that never closes in.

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

__all__ = ["margin_escape", "opens_up", "separation_escape"]

_ACTIVE = 2e-3  # m: a pair's feature within this of its distance may become the distance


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


def opens_up(
    collision: CollisionModel, q: np.ndarray, obstacles: np.ndarray, slack: float
) -> bool:
    """Along the configurations ``q [M, 6]`` (in order) every pair of a robot capsule and an
    obstacle capsule of ``obstacles [N, 7]`` closer than ``collision.clearance`` moves apart
    (its capsule separation grows from one configuration to the next) and no pair enters
    that band: a way out of a margin, or out of a contact, that never presses further in
    nor slides along a person (a monitor lets a robot inside its protective distance move
    only away; ``slack`` m: what a pair at least the clearance apart may still lose into
    it, rounding)."""
    q = np.asarray(q, float)
    keep = np.concatenate([[True], np.abs(np.diff(q, axis=0)).max(axis=1) > 1e-12])
    q = q[keep]  # the configurations it moves through (a motion rests at its ends)
    if len(q) < 2 or obstacles is None or not len(obstacles):
        return True
    band = collision.cfg.clearance
    env = collision.fast.distances(q, obstacles, 10.0)[0]  # [M, C, N]
    near = env[:-1] < band
    closing = near & (env[1:] <= env[:-1])
    entering = ~near & (env[1:] < band - slack)
    return not bool(np.any(closing | entering))


def _pair_features(
    collision: CollisionModel, q: np.ndarray, obstacles: np.ndarray, pairs: np.ndarray
) -> np.ndarray:
    """``[M, P, 5]`` distances (m) of the pairs ``pairs [P, 2]`` (robot capsule, obstacle)
    at ``q [M, 6]``: the capsules' distance, then each endpoint of one to the other capsule.
    Each bounds the distance from above and the distance is their minimum where they meet:
    two parallel segments side by side (a plate beside a forearm) have a kink there that
    any rotation closes, and only the endpoint features show both of its sides."""
    from hatraj.robot.geometry import capsule_distance, point_capsule_distance

    p1, p2 = collision.capsules_world(q)  # [M, C, 3]
    c, o = pairs[:, 0], pairs[:, 1]
    a0, a1, ra = p1[:, c], p2[:, c], collision.caps.radius[c]
    ob = np.asarray(obstacles, float)[o]
    b0, b1, rb = ob[:, :3], ob[:, 3:6], ob[:, 6]
    return np.stack(
        [
            capsule_distance(a0, a1, ra, b0, b1, rb),
            point_capsule_distance(a0, b0, b1, rb) - ra,
            point_capsule_distance(a1, b0, b1, rb) - ra,
            point_capsule_distance(b0, a0, a1, ra) - rb,
            point_capsule_distance(b1, a0, a1, ra) - rb,
        ],
        axis=-1,
    )


def _apart(collision: CollisionModel, q: np.ndarray, obstacles: np.ndarray) -> np.ndarray:
    """The joint direction ``[6]`` (largest component 1) along which the slowest-separating
    of the pairs closer than ``collision.clearance`` separates fastest: ``max t`` with
    ``G x >= t``, ``|x| <= 1`` (a linear program over the gradients ``G`` of every distance
    feature of those pairs within ``_ACTIVE`` of its pair's distance, forward differences,
    :func:`_pair_features`); zeros when no direction separates them all."""
    from scipy.optimize import linprog

    env0 = collision.fast.distances(q[None], obstacles, 10.0)[0][0]  # [C, N]
    pairs = np.argwhere(env0 < collision.cfg.clearance)
    if not len(pairs):
        return np.zeros(DOF)
    h = 1e-6  # rad: forward differences of the features (float64)
    qs = np.concatenate([q[None], q[None] + h * np.eye(DOF)])
    f = _pair_features(collision, qs, obstacles, pairs)  # [7, P, 5]
    active = f[0] <= f[0, :, :1] + _ACTIVE  # [P, 5]: the features that meet the distance
    grad = ((f[1:] - f[:1]) / h)[:, active].T  # [F, 6] m/rad
    n = len(grad)
    res = linprog(
        np.r_[np.zeros(DOF), -1.0],
        A_ub=np.hstack([-grad, np.ones((n, 1))]),
        b_ub=np.zeros(n),
        bounds=[(-1.0, 1.0)] * DOF + [(None, None)],
    )
    if not res.success or res.x[DOF] <= 0.0:
        return np.zeros(DOF)
    x = res.x[:DOF]
    return x / float(np.abs(x).max())


def separation_escape(
    collision: CollisionModel,
    q: np.ndarray,
    obstacles: np.ndarray,
    steps: Sequence[float],
    directions: int,
    rng: np.random.Generator,
    slack: float,
    segments: int = 1,
) -> np.ndarray | None:
    """A way out from ``q [6]`` inside obstacles (a planning margin around a person, a
    predicted copy of a person, or a person who moved into the robot): ``[K + 1, 6]``
    (``q``, then up to ``segments`` straight moves ending at a configuration strictly valid
    among ``obstacles [N, 7]``), each move densified at ``collision.resolution / 10`` never
    closing in on an obstacle it is within the clearance of (:func:`opens_up`) and valid
    against the table and the robot itself; ``q [1, 6]`` when ``q`` is strictly valid
    already; None when no tried move works. Directions: the one separating the slowest close
    pair fastest (:func:`_apart`), the cost's descent, each joint alone both ways, then
    ``directions`` random ones; steps (rad) shortest first. A straight joint move bends in
    the workspace: where none opens up all the way out, the move that opens up and leaves
    the closest pair farthest is taken and the search goes on from its end."""
    q = np.asarray(q, float)
    way = [q]
    for _ in range(max(int(segments), 1)):
        end, out = _escape_move(collision, way[-1], obstacles, steps, directions, rng, slack)
        if end is None:  # out already (only ``q`` itself can be), or no move opens up
            return np.stack(way) if out else None
        way.append(end)
        if out:
            return np.stack(way)
    return None


def _escape_move(
    collision: CollisionModel,
    q: np.ndarray,
    obstacles: np.ndarray,
    steps: Sequence[float],
    directions: int,
    rng: np.random.Generator,
    slack: float,
) -> tuple[np.ndarray | None, bool | None]:
    """One straight move of :func:`separation_escape` from ``q``: ``(end, True)`` out (end
    strictly valid), ``(end, False)`` the opening move that leaves the closest pair
    farthest, ``(None, None)`` none opens up; ``(None, True)``: ``q`` is out already."""
    if collision.is_valid(q, obstacles):
        return None, True
    dirs = [_apart(collision, q, obstacles), _descent(collision, q, obstacles)]
    # each joint alone both ways: where every first-order direction is flat (a pair at a
    # stationary point of its distance) a single joint often opens it to second order
    dirs += list(np.concatenate([np.eye(DOF), -np.eye(DOF)]))
    rand = rng.normal(size=(directions, DOF))
    dirs += list(rand / np.abs(rand).max(axis=1, keepdims=True))
    dirs = [d for d in dirs if np.abs(d).max() > 0]
    lo, hi = collision.lower, collision.upper
    fine = collision.cfg.resolution / 10.0  # the pairs' distances bend along a joint line
    best, best_d = None, -np.inf
    for step in sorted(float(s) for s in steps):
        for d in dirs:
            end = np.clip(q + step * d, lo, hi)
            n = int(np.ceil(np.abs(end - q).max() / fine)) + 1
            dense = q + np.linspace(0.0, 1.0, n)[:, None] * (end - q)
            if not opens_up(collision, dense, obstacles, slack):
                continue
            if collision.trajectories_verdict(np.stack([q, end])[None], None)[0] >= 0:
                continue  # the table or the robot itself
            if collision.is_valid(end, obstacles):
                return end, True
            d_end = float(collision.fast.distances(end[None], obstacles, 10.0)[0].min())
            if d_end > best_d:
                best, best_d = end, d_end
    return best, (False if best is not None else None)
