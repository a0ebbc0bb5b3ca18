"""Candidate checks and the paper's max-manipulability selection, for one scene.

- paper success: final EE within ``evaluate.position_tol`` / ``orientation_tol_deg``;
- strict validity: paper success AND waypoint 0 == q_start AND joints within the robot's
  limits AND the dense strict verdict
  (:meth:`hatraj.robot.collision.CollisionModel.trajectories_verdict`: the real meshes when
  ``collision.exact_check``);
- selection: the passing candidate with the highest final manipulability; among equal
  manipulability (goal-inpainted candidates all end at the same IK goal) the smoothest
  (lowest mean squared joint jerk).

Strict checks run in selection order and stop at the first valid candidate (the same answer
as checking all of them); ``full=True`` checks every candidate (pass rates for evaluation).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from hatraj.core.config import EvaluateConfig
from hatraj.data.metrics import final_manipulability, final_pose_errors, joint_jerk_ms
from hatraj.robot.collision import CollisionModel

__all__ = [
    "Selection",
    "check_and_select",
    "min_clearance",
    "path_clearance",
    "selection_order",
]


@dataclasses.dataclass
class Selection:
    """Checks of candidates ``[n, T, 6]``: ``paper [n]``, ``strict [n]`` (only meaningful for
    checked candidates unless ``full``), ``checked [n]``, the selected indices (-1: none),
    and per-candidate final pose errors (m, rad), manipulability and joint jerk."""

    paper: np.ndarray
    strict: np.ndarray
    checked: np.ndarray
    best_paper: int
    best_strict: int
    pos_err: np.ndarray
    ang_err: np.ndarray
    manip: np.ndarray
    jerk: np.ndarray

    @property
    def n(self) -> int:
        return len(self.paper)


def selection_order(manip: np.ndarray, jerk: np.ndarray, decimals: int = 9) -> np.ndarray:
    """Candidate indices by decreasing manipulability (rounded to ``decimals``), then
    increasing joint jerk."""
    return np.lexsort((np.asarray(jerk), -np.round(np.asarray(manip), decimals)))


def check_and_select(
    collision: CollisionModel,
    q_start: np.ndarray,
    goal_position: np.ndarray,
    goal_rotation: np.ndarray,
    obstacles: np.ndarray,
    cands: np.ndarray,
    cfg: EvaluateConfig,
    dt: float,
    full: bool = False,
    known_invalid: np.ndarray | None = None,
    stop: Callable[[], bool] | None = None,
) -> Selection:
    """Checks and selection for candidates ``cands [n, T, 6]`` (rad) of one scene.

    ``known_invalid [n]``: candidates already found strictly invalid (not checked again);
    ``stop``: a deadline test before each strict check after the first (the early-exit
    search then ends there: ``checked`` says how far it got)."""
    cands = np.asarray(cands, dtype=float)
    n = len(cands)
    if n == 0:
        z = np.zeros(0)
        zb = np.zeros(0, bool)
        return Selection(zb, zb, zb, -1, -1, z, z, z, z)
    chain = collision.chain
    pe, ae = final_pose_errors(chain, cands, goal_position, goal_rotation)
    paper = (pe < cfg.position_tol) & (ae < math.radians(cfg.orientation_tol_deg))
    pre = paper & np.all(cands[:, 0] == q_start, axis=-1)
    pre &= np.all((cands >= collision.lower) & (cands <= collision.upper), axis=(1, 2))
    manip = final_manipulability(chain, cands)
    jerk = joint_jerk_ms(cands, dt)
    order = selection_order(manip, jerk)
    strict = np.zeros(n, bool)
    checked = np.zeros(n, bool)
    if full:
        idx = np.nonzero(pre)[0]
        strict[idx] = collision.trajectories_verdict(cands[idx], obstacles, first=False) < 0
        checked[:] = True
    else:
        checked[~pre] = True
        if known_invalid is not None:
            checked[np.asarray(known_invalid, bool)] = True
        first = True
        for i in order:
            if checked[i]:
                continue
            if not first and stop is not None and stop():
                break
            first = False
            checked[i] = True
            if collision.trajectories_verdict(cands[i : i + 1], obstacles, first=False)[0] < 0:
                strict[i] = True
                break
    best_paper = next((int(i) for i in order if paper[i]), -1)
    best_strict = next((int(i) for i in order if strict[i]), -1)
    return Selection(paper, strict, checked, best_paper, best_strict, pe, ae, manip, jerk)


def min_clearance(
    collision: CollisionModel,
    q: np.ndarray,
    obstacles: np.ndarray | None = None,
    below: float | None = None,
) -> np.ndarray:
    """Smallest distance (m) over every checked pair at ``q [M, 6]`` (inside the joint
    limits), as reported for a selected trajectory: the meshes' exact value wherever it is
    below ``below`` (default ``collision.cost_margin``), else a lower bound of at least
    ``below`` (the capsules'). The capsules alone under-report it near the clearance, where
    the meshes decide validity."""
    q = np.atleast_2d(np.asarray(q, float))
    cfg = collision.cfg
    below = max(cfg.cost_margin, cfg.clearance) if below is None else float(below)
    obs = None if obstacles is None else np.asarray(obstacles, float)
    exact = collision.exact.check(q, obs, clearance=below).distance
    return np.where(exact < below, exact, np.maximum(collision.clearance(q, obs), below))


def path_clearance(
    collision: CollisionModel,
    q: np.ndarray,
    obstacles: np.ndarray | None = None,
    below: float | None = None,
) -> float:
    """``min_clearance(collision, q, obstacles, below).min()`` for the configurations
    ``q [M, 6]`` of one path (m), without measuring every close pair on the meshes: the
    capsule distance of a configuration bounds its mesh distance from below, so the
    configurations are visited in increasing capsule distance and the meshes measure only
    those (and only the pairs) that can still undercut the smallest distance found so far.
    The same value as the exhaustive minimum."""
    q = np.atleast_2d(np.asarray(q, float))
    cfg = collision.cfg
    below = max(cfg.cost_margin, cfg.clearance) if below is None else float(below)
    obs = None if obstacles is None else np.asarray(obstacles, float)
    has_obs = obs is not None and len(obs) > 0
    # compiled capsule lower bound of each configuration [M]
    _, lower = collision.fast.lower_bounds(q, obs if has_obs else None, fine_below=below)
    best = collision.exact.min_distance(q, obs, below)  # exact where below ``below``
    if best < below:
        return best
    return max(float(lower.min()), below)
