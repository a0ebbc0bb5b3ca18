"""Evaluation layer: per-scene rows from :class:`~hatraj.planner.Planner` and the baselines,
the paper's Tables I and II, the claims checks and the figures."""
