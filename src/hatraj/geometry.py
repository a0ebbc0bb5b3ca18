"""Segment and capsule distances, batched, in numpy or torch (differentiable, NaN-free).

A capsule is the set of points within ``radius`` of the segment ``[p1, p2]``; as a feature it
is the paper's 7-vector ``[p1 (3), p2 (3), radius]`` (``obstacles`` equation).
"""

from __future__ import annotations

import numpy as np

from hatraj._array import Array, xp

__all__ = [
    "capsule_distance",
    "fit_enclosing_capsule",
    "point_capsule_distance",
    "segment_distance",
]

_EPS = 1e-12


def _dot(a: Array, b: Array) -> Array:
    return (a * b).sum(-1)


def segment_distance(p1: Array, q1: Array, p2: Array, q2: Array) -> Array:
    """Distance between segments ``[p1, q1]``, ``[p2, q2]`` (``[..., 3]``, broadcast) -> ``[...]``.

    Closest points by clamped parameters (Ericson, Real-Time Collision Detection, 5.1.9), with
    safe denominators so parallel and zero-length segments give finite values and gradients.
    """
    m = xp(p1)
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e = _dot(d1, d1), _dot(d2, d2)
    b, c, f = _dot(d1, d2), _dot(d1, r), _dot(d2, r)
    one = m.ones_like(a)
    a_ok, e_ok = a > _EPS, e > _EPS
    a_s, e_s = m.where(a_ok, a, one), m.where(e_ok, e, one)
    denom = a * e - b * b
    den_ok = denom > 1e-9 * a_s * e_s
    den_s = m.where(den_ok, denom, one)
    s = m.where(den_ok, m.clip((b * f - c * e) / den_s, 0.0, 1.0), 0.0 * a)
    t = (b * s + f) / e_s
    s = m.where(
        t < 0.0,
        m.clip(-c / a_s, 0.0, 1.0),
        m.where(t > 1.0, m.clip((b - c) / a_s, 0.0, 1.0), s),
    )
    t = m.clip(t, 0.0, 1.0)
    # degenerate segments (points)
    s = m.where(a_ok, s, 0.0 * a)
    t = m.where(e_ok, m.where(a_ok, t, m.clip(f / e_s, 0.0, 1.0)), 0.0 * e)
    s = m.where(a_ok & ~e_ok, m.clip(-c / a_s, 0.0, 1.0), s)
    diff = (p1 + d1 * s[..., None]) - (p2 + d2 * t[..., None])
    return m.sqrt(m.clip(_dot(diff, diff), 1e-18, None))


def capsule_distance(p1: Array, q1: Array, r1: Array, p2: Array, q2: Array, r2: Array) -> Array:
    """Signed distance (m) between capsules; negative means penetration depth."""
    return segment_distance(p1, q1, p2, q2) - r1 - r2


def point_capsule_distance(x: Array, p: Array, q: Array, r: Array) -> Array:
    """Signed distance from points ``x [..., 3]`` to capsules (broadcast)."""
    m = xp(x)
    d = q - p
    dd = _dot(d, d)
    t = m.clip(_dot(x - p, d) / m.where(dd > _EPS, dd, m.ones_like(dd)), 0.0, 1.0)
    diff = x - (p + d * t[..., None])
    return m.sqrt(m.clip(_dot(diff, diff), 1e-18, None)) - r


def fit_enclosing_capsule(points: np.ndarray, padding: float = 0.0) -> tuple[np.ndarray, ...]:
    """A capsule ``(p1 [3], p2 [3], radius)`` containing every point of ``points [V, 3]``.

    The axis is the principal direction of the points, through the centre of their
    cross-section's bounding box; the radius is the largest distance to that axis plus
    ``padding``; the endpoints are the tightest that keep each point inside the end caps.
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2:
        raise ValueError(f"points must be [V >= 2, 3], got {pts.shape}")
    centre = pts.mean(0)
    _, _, vt = np.linalg.svd(pts - centre, full_matrices=False)
    axis = vt[0]
    u, v = vt[1], vt[2]
    pu, pv = (pts - centre) @ u, (pts - centre) @ v
    centre = centre + u * 0.5 * (pu.max() + pu.min()) + v * 0.5 * (pv.max() + pv.min())
    rel = pts - centre
    s = rel @ axis
    perp2 = np.maximum((rel * rel).sum(1) - s * s, 0.0)
    radius = float(np.sqrt(perp2.max())) + padding
    half = np.sqrt(np.maximum(radius * radius - perp2, 0.0))
    lo = float(np.min(s + half))  # start of the segment: every point has s >= lo - half
    hi = float(np.max(s - half))
    if lo > hi:
        lo = hi = 0.5 * (lo + hi)
    return centre + lo * axis, centre + hi * axis, radius
