"""Fixed-length trajectories ``[T, 6]`` (the paper's ``trajectoryData``) from planner paths."""

from __future__ import annotations

import numpy as np

__all__ = [
    "RESAMPLERS",
    "path_length",
    "resample_keep_vertices",
    "resample_path",
    "resample_uniform",
]


def path_length(path: np.ndarray) -> float:
    """Joint-space (Euclidean, rad) length of a polyline ``[K, 6]``."""
    path = np.asarray(path, dtype=float)
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def _checked(path: np.ndarray, horizon: int) -> np.ndarray:
    """``path`` as a float ``[K >= 2, dof]`` array; ``horizon >= 2``."""
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or len(path) < 2:
        raise ValueError(f"path must be [K >= 2, dof], got {path.shape}")
    if horizon < 2:
        raise ValueError(f"horizon must be >= 2, got {horizon}")
    return path


def resample_uniform(path: np.ndarray, horizon: int) -> np.ndarray:
    """Resample a polyline ``[K, 6]`` to ``[horizon, 6]`` waypoints at uniform joint-space arc
    length. Waypoint 0 is ``path[0]`` and waypoint ``horizon - 1`` is ``path[-1]`` exactly."""
    path = _checked(path, horizon)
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


def resample_keep_vertices(path: np.ndarray, horizon: int) -> np.ndarray:
    """Resample a polyline ``[K, 6]`` to ``[horizon, 6]`` waypoints that keep every vertex.

    Each segment gets a share of the ``horizon - 1`` steps proportional to its length (at
    least one; largest remainders first), and its waypoints are evenly spaced on it: the
    trajectory traces exactly the planner's polyline, so a path whose edges were valid stays
    valid (uniform arc-length resampling cuts corners). Paths with more than ``horizon``
    vertices cannot keep them all and fall back to :func:`resample_uniform`. Waypoint 0 and
    ``horizon - 1`` are ``path[0]`` and ``path[-1]`` exactly."""
    path = _checked(path, horizon)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 0])  # drop repeated vertices
    path = path[keep]
    seg = seg[seg > 0]
    if len(path) < 2:
        return np.repeat(path[:1], horizon, axis=0)
    if len(path) > horizon:
        return resample_uniform(path, horizon)
    steps = horizon - 1
    n = len(seg)
    share = seg / seg.sum() * (steps - n)  # one step each, the rest by length
    counts = 1 + np.floor(share).astype(int)
    rest = steps - counts.sum()
    counts[np.argsort(-(share - np.floor(share)), kind="stable")[:rest]] += 1
    pieces = [
        path[i] + (np.arange(c)[:, None] / c) * (path[i + 1] - path[i])
        for i, c in enumerate(counts)
    ]
    out = np.concatenate([*pieces, path[-1:]])
    out[0] = path[0]
    return out


RESAMPLERS = ("keep_vertices", "uniform")


def resample_path(path: np.ndarray, horizon: int, method: str) -> np.ndarray:
    """``path [K, 6]`` -> ``[horizon, 6]`` by ``method`` (one of :data:`RESAMPLERS`)."""
    if method == "keep_vertices":
        return resample_keep_vertices(path, horizon)
    if method == "uniform":
        return resample_uniform(path, horizon)
    raise ValueError(f"resample method must be one of {RESAMPLERS}, got {method!r}")
