"""Configurations at a chosen mesh distance from a chosen boundary (table, self, human, tool).

For starts near the margin (the new-scene benchmark's ``near_start`` family) and for the tests
that every stage gives one verdict near every boundary: bisection on the straight joint
segment from a configuration that keeps more than the distance from everything to one in
contact with the boundary, with the mesh verdict at that distance as the test
(:meth:`hatraj.robot.mesh_check.MeshChecker.verdict`), then the kind of the closest pair
checked on the meshes.
"""

from __future__ import annotations

import numpy as np

from hatraj.core.config import BOUNDARIES
from hatraj.robot.collision import REASONS, CollisionModel
from hatraj.robot.ur5 import DOF

__all__ = ["BOUNDARIES", "boundary_of", "config_near"]

_REASON = {"table": REASONS.index("floor"), "self": REASONS.index("self")}
_REASON["human"] = REASONS.index("environment")


def boundary_of(pair: str) -> str:
    """The boundary kind of a mesh pair name (``"tool|obstacle 0"`` -> ``"tool"``,
    ``"upper_arm_link|table"`` -> ``"table"``, ``"a|obstacle 1"`` -> ``"human"``)."""
    a, _, b = pair.partition("|")
    if "tool" in (a, b):
        return "tool"
    if b == "table":
        return "table"
    return "human" if b.startswith("obstacle") else "self"


def config_near(
    collision: CollisionModel,
    obstacles: np.ndarray | None,
    kind: str,
    distance: float,
    rng: np.random.Generator,
    tries: int = 200,
    iterations: int = 30,
    box: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray | None:
    """A configuration ``[6]`` (rad) whose smallest mesh distance over every checked pair is
    ``distance`` (m; within the bisection's resolution, below 0.1 mm) and whose closest pair
    is of ``kind`` (:data:`BOUNDARIES`; ``tool``: the F/T sensor + plate against anything),
    or None after ``tries`` draws. ``box``: ``(lower [6], upper [6])`` rad the draws are
    made in (the joint limits by default)."""
    if kind not in BOUNDARIES:
        raise ValueError(f"kind must be one of {BOUNDARIES}, got {kind!r}")
    if kind == "human" and (obstacles is None or not len(obstacles)):
        raise ValueError("kind 'human' needs obstacles")
    ex = collision.exact
    lo_q, hi_q = (collision.lower, collision.upper) if box is None else box
    for _ in range(tries):
        far = rng.uniform(lo_q, hi_q, (8, DOF))
        far = far[ex.verdict(far, obstacles, clearance=distance + 0.005) < 0]
        near = rng.uniform(lo_q, hi_q, (32, DOF))
        v = ex.check(near, obstacles, clearance=0.0)
        if kind == "tool":
            hit = np.array(
                [r > 0 and boundary_of(c) == "tool" for r, c in zip(v.reason, v.closest)]
            )
        else:
            hit = v.reason == _REASON[kind]
        if not len(far) or not hit.any():
            continue
        a, b = far[0], near[np.nonzero(hit)[0][0]]
        lo, hi = 0.0, 1.0  # valid at ``distance`` at lo, not at hi
        for _ in range(iterations):
            mid = 0.5 * (lo + hi)
            ok = ex.verdict((a + mid * (b - a))[None], obstacles, clearance=distance)[0] < 0
            lo, hi = (mid, hi) if ok else (lo, mid)
        q = a + lo * (b - a)
        c = ex.check(q[None], obstacles, clearance=distance + 1e-4)
        if c.reason[0] > 0 and c.distance[0] >= distance and boundary_of(c.closest[0]) == kind:
            return q
    return None
