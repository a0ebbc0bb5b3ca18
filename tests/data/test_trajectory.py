import numpy as np
import pytest

from hatraj.data.trajectory import path_length, resample_keep_vertices, resample_uniform


def test_resample_uniform_keeps_exact_ends_and_uniform_spacing():
    rng = np.random.default_rng(0)
    path = np.cumsum(rng.normal(size=(7, 6)), axis=0)
    out = resample_uniform(path, 64)
    assert out.shape == (64, 6)
    assert np.array_equal(out[0], path[0]) and np.array_equal(out[-1], path[-1])
    # every waypoint lies on the polyline, at uniform arc length
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    cum = np.concatenate([[0], np.cumsum(seg)])
    s = np.linspace(0, cum[-1], 64)
    for k in (1, 20, 40, 62):
        i = np.searchsorted(cum, s[k], side="right") - 1
        f = (s[k] - cum[i]) / seg[i]
        np.testing.assert_allclose(out[k], path[i] + f * (path[i + 1] - path[i]), atol=1e-9)
    assert path_length(out) <= path_length(path) + 1e-9


def test_resample_straight_line_and_errors():
    a, b = np.zeros(6), np.ones(6)
    out = resample_uniform(np.stack([a, b]), 5)
    np.testing.assert_allclose(out[:, 0], [0, 0.25, 0.5, 0.75, 1.0])
    assert resample_uniform(np.stack([a, a]), 4).shape == (4, 6)
    with pytest.raises(ValueError, match="path"):
        resample_uniform(a[None], 4)


def test_resample_keep_vertices_traces_the_polyline_through_every_vertex():
    rng = np.random.default_rng(1)
    path = np.cumsum(rng.normal(size=(6, 6)), axis=0)
    out = resample_keep_vertices(path, 64)
    assert out.shape == (64, 6)
    assert np.array_equal(out[0], path[0]) and np.array_equal(out[-1], path[-1])
    for v in path:  # every vertex is a waypoint
        assert np.min(np.linalg.norm(out - v, axis=1)) < 1e-12
    # same geometric path: same length (uniform resampling cuts corners and is shorter)
    assert path_length(out) == pytest.approx(path_length(path), rel=1e-12)
    assert path_length(resample_uniform(path, 64)) < path_length(path)
    # more vertices than waypoints: falls back to uniform arc length
    long = np.cumsum(rng.normal(size=(80, 6)), axis=0)
    np.testing.assert_allclose(resample_keep_vertices(long, 16), resample_uniform(long, 16))
