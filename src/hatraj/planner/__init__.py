"""Planner layer: the user's :class:`Planner` (sample, check, select, refine), the
baselines, the selection rule and the refinement; evaluation and the CLI call it."""

from hatraj.planner.planner import Planner, PlanResult

__all__ = ["PlanResult", "Planner"]
