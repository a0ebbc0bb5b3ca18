"""Segment and capsule distances, batched, in numpy or torch (differentiable, NaN-free).

A capsule is the set of points within ``radius`` of the segment ``[p1, p2]``; as a feature it
is the paper's 7-vector ``[p1 (3), p2 (3), radius]`` (``obstacles`` equation).
"""

from __future__ import annotations

import numpy as np

from hatraj.core.arrays import Array, xp

__all__ = [
    "capsule_distance",
    "capsule_mesh",
    "cluster_vertices",
    "cylinder_cover",
    "cylinder_points",
    "fit_capsule_set",
    "fit_enclosing_capsule",
    "point_capsule_distance",
    "segment_closest",
    "segment_distance",
    "subdivide_triangles",
]

_EPS = 1e-12
# the cover's inner face ring (a shape of the construction, not a tolerance: the verification
# of :func:`cylinder_cover` inflates the cover wherever these leave a point uncovered)
_INNER_CHORDS = 3
_INNER_RADIUS = 0.75  # x the cylinder radius (capped by the length)
_INNER_OFFSET = 0.35  # x the cylinder radius: the chords' distance from the axis
_RIM_FRONT = 3.2  # front rim capsules' radius / face tolerance (a corner needs < 2 + sqrt 2)
_RIM_BACK = 2.5  # back rim capsules' radius / back tolerance


def _dot(a: Array, b: Array) -> Array:
    return (a * b).sum(-1)


def segment_distance(p1: Array, q1: Array, p2: Array, q2: Array) -> Array:
    """Distance between segments ``[p1, q1]``, ``[p2, q2]`` (``[..., 3]``, broadcast) -> ``[...]``
    at their closest points (:func:`segment_closest`)."""
    s, t = segment_closest(p1, q1, p2, q2)
    m = xp(p1)
    diff = (p1 + (q1 - p1) * s[..., None]) - (p2 + (q2 - p2) * t[..., None])
    return m.sqrt(m.clip(_dot(diff, diff), 1e-18, None))


def segment_closest(p1: Array, q1: Array, p2: Array, q2: Array) -> tuple[Array, Array]:
    """Parameters ``(s, t)`` in [0, 1] (``[...]``) of the closest points ``p1 + s (q1 - p1)``
    and ``p2 + t (q2 - p2)`` of two segments (``[..., 3]``, broadcast).

    Clamped parameters (Ericson, Real-Time Collision Detection, 5.1.9), with safe
    denominators so parallel and zero-length segments give finite values and gradients.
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
    return s, t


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

    Each of the three principal directions of the points is tried as the axis (through the
    centre of the cross-section's bounding box); the radius is the largest distance to that
    axis plus ``padding``, the endpoints the tightest that keep each point inside the end
    caps; the thinnest capsule is returned (the shortest among equally thin ones).
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2:
        raise ValueError(f"points must be [V >= 2, 3], got {pts.shape}")
    mean = pts.mean(0)
    _, _, vt = np.linalg.svd(pts - mean, full_matrices=False)
    best, best_vol = None, (np.inf, np.inf)
    for a in range(len(vt)):
        axis = vt[a]
        u, v = vt[(a + 1) % 3], vt[(a + 2) % 3]
        pu, pv = (pts - mean) @ u, (pts - mean) @ v
        centre = mean + u * 0.5 * (pu.max() + pu.min()) + v * 0.5 * (pv.max() + pv.min())
        rel = pts - centre
        s = rel @ axis
        perp2 = np.maximum((rel * rel).sum(1) - s * s, 0.0)
        radius = float(np.sqrt(perp2.max())) + padding
        half = np.sqrt(np.maximum(radius * radius - perp2, 0.0))
        lo = float(np.min(s + half))  # start of the segment: every point has s >= lo - half
        hi = float(np.max(s - half))
        if lo > hi:
            lo = hi = 0.5 * (lo + hi)
        cap = (centre + lo * axis, centre + hi * axis, radius)
        score = (round(radius, 4), hi - lo)
        if best is None or score < best_vol:
            best, best_vol = cap, score
    return best


def _capsule_volume(p1: np.ndarray, p2: np.ndarray, r: float) -> float:
    return float(np.pi * r * r * (np.linalg.norm(p2 - p1) + 4.0 * r / 3.0))


def subdivide_triangles(
    vertices: np.ndarray, triangles: np.ndarray, max_edge: float
) -> tuple[np.ndarray, np.ndarray]:
    """Split triangles at edge midpoints (1 -> 4) until no edge is longer than ``max_edge``
    (m). The small triangles cover the original surface exactly. Returns ``(vertices [V', 3],
    triangles [F', 3])``."""
    verts = np.asarray(vertices, dtype=float)
    tris = np.asarray(triangles, dtype=np.int64)
    if max_edge <= 0:
        raise ValueError(f"max_edge must be > 0, got {max_edge}")
    done, todo = [], verts[tris]  # [F, 3, 3] corner coordinates
    while len(todo):
        e = np.linalg.norm(todo - np.roll(todo, -1, axis=1), axis=-1).max(-1)
        done.append(todo[e <= max_edge])
        big = todo[e > max_edge]
        a, b, c = big[:, 0], big[:, 1], big[:, 2]
        ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
        todo = np.concatenate(
            [np.stack(t, axis=1) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))]
        )
    corners = np.concatenate(done).reshape(-1, 3)
    uniq, inv = np.unique(np.round(corners, 12), axis=0, return_inverse=True)
    return uniq, inv.reshape(-1, 3)


def fit_capsule_set(
    vertices: np.ndarray,
    triangles: np.ndarray,
    count: int,
    padding: float = 0.0,
    max_edge: float = 0.01,
    cuts: tuple[float, ...] = (0.2, 0.35, 0.5, 0.65, 0.8),
) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """``count`` capsules whose union contains every triangle of a mesh.

    The mesh is first subdivided so that no edge exceeds ``max_edge`` (m). Greedy binary
    splitting: start with all triangles in one group; each group's candidate splits cut
    its triangle centroids along each of its three principal axes at the quantiles
    ``cuts``; the split that removes the most enclosing-capsule volume over all groups is
    made, until there are ``count`` groups. Each group's capsule encloses every vertex of
    every triangle assigned to it; a capsule is convex, so it contains those triangles
    whole, and the union of the capsules contains the mesh surface exactly (no sampling).
    ``vertices [V, 3]`` m, ``triangles [F, 3]`` int; returns ``[(p1 [3], p2 [3], radius)]``.
    """
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    tris = np.asarray(triangles, dtype=np.int64)
    if tris.ndim != 2 or tris.shape[1] != 3 or len(tris) == 0:
        raise ValueError(f"triangles must be [F >= 1, 3], got {tris.shape}")
    verts, tris = subdivide_triangles(vertices, tris, max_edge)
    centroids = verts[tris].mean(1)

    def fit(group: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        used = np.zeros(len(verts), dtype=bool)
        used[tris[group].ravel()] = True
        return fit_enclosing_capsule(verts[used], padding)

    def best_split(group: np.ndarray, cap: tuple) -> tuple | None:
        if len(group) < 2:
            return None
        c = centroids[group] - centroids[group].mean(0)
        _, _, vt = np.linalg.svd(c, full_matrices=False)
        best = None
        for axis in vt:
            s = c @ axis
            for q in cuts:
                cut = np.quantile(s, q)
                lo, hi = group[s <= cut], group[s > cut]
                if len(lo) == 0 or len(hi) == 0:
                    continue
                cl, ch = fit(lo), fit(hi)
                gain = _capsule_volume(*cap) - _capsule_volume(*cl) - _capsule_volume(*ch)
                if best is None or gain > best[0]:
                    best = (gain, (lo, cl), (hi, ch))
        return best

    everything = np.arange(len(tris))
    groups = [(everything, fit(everything))]
    splits = [best_split(*groups[0])]
    while len(groups) < count and any(s is not None for s in splits):
        k = max((i for i, s in enumerate(splits) if s is not None), key=lambda i: splits[i][0])
        _, a, b = splits[k]
        groups[k : k + 1] = [a, b]
        splits[k : k + 1] = [best_split(*a), best_split(*b)]
    return [cap for _, cap in groups]


def cluster_vertices(
    vertices: np.ndarray, triangles: np.ndarray, cell: float
) -> tuple[np.ndarray, np.ndarray]:
    """Simplify a mesh for drawing by vertex clustering: the vertices of each ``cell``-sized
    (m) grid cube merge into their mean; triangles that collapse are dropped. ``vertices
    [V, 3]``, ``triangles [F, 3]`` -> ``(vertices [V', 3], triangles [F', 3])``."""
    verts = np.asarray(vertices, dtype=float)
    tris = np.asarray(triangles, dtype=np.int64)
    if cell <= 0:
        raise ValueError(f"cell must be > 0, got {cell}")
    keys = np.floor(verts / cell).astype(np.int64)
    _, label, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    label = label.reshape(-1)
    merged = np.zeros((len(counts), 3))
    np.add.at(merged, label, verts)
    merged /= counts[:, None]
    t = label[tris]
    keep = (t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2]) & (t[:, 0] != t[:, 2])
    t = t[keep]
    first = np.unique(np.sort(t, axis=1), axis=0, return_index=True)[1]
    return merged, t[np.sort(first)]


def capsule_mesh(
    p1: np.ndarray, p2: np.ndarray, radius: float, segments: int = 16
) -> tuple[np.ndarray, np.ndarray]:
    """A triangle mesh of the capsule ``(p1 [3], p2 [3], radius)`` (m) for drawing:
    ``segments`` facets around, ``segments // 2`` rings per end cap."""
    p1, p2 = np.asarray(p1, dtype=float), np.asarray(p2, dtype=float)
    if segments < 3:
        raise ValueError(f"segments must be >= 3, got {segments}")
    axis = p2 - p1
    length = float(np.linalg.norm(axis))
    z = axis / length if length > 1e-12 else np.array([0.0, 0.0, 1.0])
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    rings = max(2, segments // 2)
    # polar angle from -pi/2 (p1's pole) to pi/2 (p2's pole); the equator ring is doubled
    lat = np.concatenate(
        [np.linspace(-np.pi / 2, 0, rings + 1), np.linspace(0, np.pi / 2, rings + 1)]
    )
    centre = np.concatenate([np.zeros(rings + 1), np.ones(rings + 1)])
    phi = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    ring = np.cos(lat)[:, None, None] * (
        np.cos(phi)[None, :, None] * x + np.sin(phi)[None, :, None] * y
    )
    pts = radius * (ring + np.sin(lat)[:, None, None] * z) + (p1 + centre[:, None, None] * axis)
    verts = pts.reshape(-1, 3)
    n_lat = len(lat)
    i, j = np.meshgrid(np.arange(n_lat - 1), np.arange(segments), indexing="ij")
    a = i * segments + j
    b = i * segments + (j + 1) % segments
    c, d = a + segments, b + segments
    tris = np.concatenate([np.stack([a, b, d], -1), np.stack([a, d, c], -1)]).reshape(-1, 3)
    return verts, tris


def _chord_ring(
    n: int, rho: float, r: float, z: float, half: float, phase: float = 0.0
) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """``n`` capsules of radius ``r`` along the sides of a regular polygon of apothem ``rho``
    in the plane ``z`` (each segment ``2 * half`` long, centred on its side)."""
    out = []
    for k in range(n):
        th = phase + 2.0 * np.pi * k / n
        c = np.array([rho * np.cos(th), rho * np.sin(th), z])
        t = np.array([-np.sin(th), np.cos(th), 0.0])
        out.append((c - half * t, c + half * t, float(r)))
    return out


def cylinder_points(radius: float, length: float, spacing: float) -> np.ndarray:
    """Points ``[P, 3]`` of the solid cylinder ``x^2 + y^2 <= radius^2, 0 <= z <= length``:
    its two rim circles, both faces and the side on a grid of about ``spacing`` (m), and the
    interior on a grid of ``4 * spacing``."""
    if radius <= 0 or length < 0 or spacing <= 0:
        raise ValueError("radius and spacing must be > 0, length >= 0")
    n_th = max(8, int(np.ceil(2 * np.pi * radius / spacing)))
    th = np.linspace(0.0, 2 * np.pi, n_th, endpoint=False)
    zs = np.linspace(0.0, length, max(2, int(np.ceil(length / spacing)) + 1))
    rs = np.linspace(0.0, radius, max(2, int(np.ceil(radius / spacing)) + 1))
    ring = np.stack([np.cos(th), np.sin(th)], 1)
    side = np.concatenate([np.c_[radius * ring, np.full(n_th, z)] for z in zs])
    disc = np.concatenate([np.c_[r * ring, np.zeros(n_th)] for r in rs])
    faces = np.concatenate([disc, disc + [0.0, 0.0, length]])
    ri = np.linspace(0.0, radius, max(2, int(np.ceil(radius / (4 * spacing))) + 1))
    zi = np.linspace(0.0, length, max(2, int(np.ceil(length / (4 * spacing))) + 1))
    th_i = np.linspace(0.0, 2 * np.pi, max(8, n_th // 4), endpoint=False)
    ring_i = np.stack([np.cos(th_i), np.sin(th_i)], 1)
    inner = np.concatenate([np.c_[r * ring_i, np.full(len(th_i), z)] for r in ri for z in zi])
    return np.concatenate([side, faces, inner])


def cylinder_cover(
    radius: float,
    length: float,
    face_tolerance: float,
    back_tolerance: float,
    rim_capsules: int,
    spacing: float = 5e-4,
) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Capsules ``[(p1 [3], p2 [3], r)]`` whose union contains the solid cylinder of
    ``radius`` and ``length`` along +z from the origin (the F/T sensor + plate in ``tool0``),
    keeping its front face (z = length) flat: nothing of the cover lies more than about
    ``face_tolerance`` in front of it, nor more than ``back_tolerance`` behind z = 0.

    A right-angle rim is covered by a capsule lying along it with protrusion ``e`` on both
    sides when its radius is below (2 + sqrt 2) e, so the cover is: ``rim_capsules``
    capsules along the front rim (radius 3.2 x ``face_tolerance``), as many along the back
    rim (2.5 x ``back_tolerance``), and a ring of 3 wide capsules just behind the front face
    for its middle. Containment is then verified on :func:`cylinder_points` at ``spacing``;
    where a point is less than ``spacing`` inside (the grid's gap), every radius grows by
    the deficit, so the result always contains the cylinder (conservative, never "valid"
    where the cylinder is not).
    """
    if rim_capsules < 3:
        raise ValueError("rim_capsules must be >= 3")
    if face_tolerance <= 0 or back_tolerance <= 0:
        raise ValueError("face_tolerance and back_tolerance must be > 0")
    R, L, ef, eb = float(radius), float(length), float(face_tolerance), float(back_tolerance)
    n = int(rim_capsules)
    half = R * np.sin(np.pi / n)  # reaches the rim point at each polygon vertex
    rf = _RIM_FRONT * ef
    rb = _RIM_BACK * eb
    af = np.sqrt(max(rf * rf - (rf - ef) ** 2, 0.0))
    ab = np.sqrt(max(rb * rb - (rb - eb) ** 2, 0.0))
    caps = _chord_ring(n, max(R - af, 0.0), rf, L + ef - rf, half)
    caps += _chord_ring(n, max(R - ab, 0.0), rb, rb - eb, half)
    ri = min(_INNER_RADIUS * R, 0.5 * (L + ef + eb))
    rho = _INNER_OFFSET * R
    k = _INNER_CHORDS
    caps += _chord_ring(k, rho, ri, L + ef - ri, 0.5 * rho * np.tan(np.pi / k), np.pi / k)
    pts = cylinder_points(R, L, spacing)
    d = np.min(
        [point_capsule_distance(pts, a, b, np.asarray(r)) for a, b, r in caps], axis=0
    )  # [P] signed distance of each point to the union (< 0: inside)
    grow = max(float(d.max()) + spacing, 0.0)
    return [(a, b, r + grow) for a, b, r in caps]
