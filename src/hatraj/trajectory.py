"""Fixed-length trajectories ``[T, 6]`` (the paper's ``trajectoryData``) from planner paths."""

from __future__ import annotations

import numpy as np

__all__ = ["path_length", "resample_uniform"]


def path_length(path: np.ndarray) -> float:
    """Joint-space (Euclidean, rad) length of a polyline ``[K, 6]``."""
    path = np.asarray(path, dtype=float)
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def resample_uniform(path: np.ndarray, horizon: int) -> np.ndarray:
    """Resample a polyline ``[K, 6]`` to ``[horizon, 6]`` waypoints at uniform joint-space arc
    length. Waypoint 0 is ``path[0]`` and waypoint ``horizon - 1`` is ``path[-1]`` exactly."""
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or len(path) < 2:
        raise ValueError(f"path must be [K >= 2, dof], got {path.shape}")
    if horizon < 2:
        raise ValueError(f"horizon must be >= 2, got {horizon}")
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    total = cum[-1]
    if total <= 0:
        return np.repeat(path[:1], horizon, axis=0)
    s = np.linspace(0.0, total, horizon)
    idx = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
    frac = np.where(seg[idx] > 0, (s - cum[idx]) / np.where(seg[idx] > 0, seg[idx], 1.0), 0.0)
    out = path[idx] + frac[:, None] * (path[idx + 1] - path[idx])
    out[0], out[-1] = path[0], path[-1]
    return out
