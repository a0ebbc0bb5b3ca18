"""Drawing geometry: capsule meshes and vertex clustering."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from hatraj.robot.geometry import capsule_mesh, cluster_vertices, point_capsule_distance


def test_capsule_mesh_lies_on_the_capsule_and_is_closed() -> None:
    p1, p2, r = np.array([0.1, -0.2, 0.3]), np.array([0.4, 0.1, 0.9]), 0.07
    v, f = capsule_mesh(p1, p2, r, 12)
    d = point_capsule_distance(v, p1, p2, np.float64(r))
    assert np.abs(d).max() < 1e-9  # every vertex on the surface
    # both poles reached
    assert np.linalg.norm(v - p1, axis=1).min() == pytest.approx(r, abs=1e-9)
    assert np.linalg.norm(v - p2, axis=1).min() == pytest.approx(r, abs=1e-9)
    # watertight up to the duplicated pole / equator vertices: merge coincident vertices,
    # then every non-degenerate edge is shared by exactly two triangles
    _, ids = np.unique(np.round(v, 9), axis=0, return_inverse=True)
    t = ids.reshape(-1)[f]
    t = t[(t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2]) & (t[:, 0] != t[:, 2])]
    edges = Counter(
        tuple(sorted(e))
        for tri in t
        for e in ((tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0]))
    )
    assert set(edges.values()) == {2}
    with pytest.raises(ValueError, match="segments"):
        capsule_mesh(p1, p2, r, 2)


def test_cluster_vertices_simplifies_within_a_cell(robot) -> None:
    _, _, v, f = max(robot.visual_meshes, key=lambda m: len(m[2]))
    cell = 0.01
    v2, f2 = cluster_vertices(v, f, cell)
    assert len(v2) < len(v) / 5 and len(f2) < len(f) / 5 and len(f2) > 100
    # each merged vertex is the mean of vertices of one cell: within a cell diagonal of one
    nearest = np.min(np.linalg.norm(v2[:, None] - v[None, ::7], axis=-1), axis=1)
    assert nearest.max() < np.sqrt(3) * cell + 7e-3
    assert f2.min() >= 0 and f2.max() < len(v2)
    assert (f2[:, 0] != f2[:, 1]).all() and (f2[:, 1] != f2[:, 2]).all()
    assert len(np.unique(np.sort(f2, axis=1), axis=0)) == len(f2)  # no duplicates
    # the outline is kept: bounding boxes agree to a cell
    assert np.abs(v2.min(0) - v.min(0)).max() < cell and np.abs(v2.max(0) - v.max(0)).max() < cell
    with pytest.raises(ValueError, match="cell"):
        cluster_vertices(v, f, 0.0)
