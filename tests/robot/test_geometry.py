import coal
import numpy as np
import pytest
import torch

from hatraj.robot.geometry import (
    capsule_distance,
    fit_enclosing_capsule,
    point_capsule_distance,
    segment_distance,
)


def _coal_capsule(p1, p2, r):
    axis = p2 - p1
    length = float(np.linalg.norm(axis))
    z = axis / length if length > 0 else np.array([0.0, 0.0, 1.0])
    x = np.cross(z, [1.0, 0.0, 0.0])
    if np.linalg.norm(x) < 1e-6:
        x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(z, x), z], axis=1)
    return coal.Capsule(r, length), coal.Transform3s(R, 0.5 * (p1 + p2))


def test_capsule_distance_matches_coal():
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(300):
        p1, q1, p2, q2 = rng.uniform(-0.5, 0.5, (4, 3))
        r1, r2 = rng.uniform(0.02, 0.1, 2)
        ours = float(capsule_distance(p1, q1, r1, p2, q2, r2))
        g1, t1 = _coal_capsule(p1, q1, r1)
        g2, t2 = _coal_capsule(p2, q2, r2)
        res = coal.DistanceResult()
        ref = coal.distance(g1, t1, g2, t2, coal.DistanceRequest(), res)
        if ref > 0:  # coal reports penetration depth differently; compare separated pairs
            assert ours == pytest.approx(ref, abs=1e-6)
            checked += 1
        else:
            assert ours <= 1e-6
    assert checked > 200


def test_segment_distance_special_cases():
    z = np.zeros(3)
    ex, ey = np.eye(3)[0], np.eye(3)[1]
    # parallel, overlapping
    assert segment_distance(z, ex, ey, ey + ex) == pytest.approx(1.0)
    # parallel, disjoint along the axis
    assert segment_distance(z, ex, 3 * ex + ey, 4 * ex + ey) == pytest.approx(np.sqrt(5.0))
    # point vs segment, point vs point
    assert segment_distance(ey, ey, z, ex) == pytest.approx(1.0)
    assert segment_distance(ey, ey, ex, ex) == pytest.approx(np.sqrt(2.0))
    # crossing
    assert segment_distance(-ex, ex, -ey + 0.2 * np.eye(3)[2], ey + 0.2 * np.eye(3)[2]) == (
        pytest.approx(0.2)
    )


def test_torch_gradients_finite_at_degenerate_and_parallel():
    cases = [
        ([0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]),  # parallel
        ([0, 0, 0], [0, 0, 0], [0, 1, 0], [1, 1, 0]),  # point vs segment
        ([0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0]),  # coincident points
        ([0, 0, 0], [1, 0, 0], [0, 0, 0], [1, 0, 0]),  # identical segments
    ]
    for c in cases:
        pts = [torch.tensor(v, dtype=torch.float64, requires_grad=True) for v in c]
        d = segment_distance(*pts)
        d.backward()
        for p in pts:
            assert torch.isfinite(p.grad).all()
    # numpy and torch agree
    rng = np.random.default_rng(1)
    a = rng.normal(size=(50, 4, 3))
    ref = segment_distance(a[:, 0], a[:, 1], a[:, 2], a[:, 3])
    t = torch.tensor(a)
    np.testing.assert_allclose(segment_distance(t[:, 0], t[:, 1], t[:, 2], t[:, 3]).numpy(), ref)


def test_fit_enclosing_capsule_contains_all_points():
    rng = np.random.default_rng(2)
    pts = rng.normal(size=(500, 3)) * [0.3, 0.05, 0.02] + [1.0, 2.0, 3.0]
    p1, p2, r = fit_enclosing_capsule(pts, padding=0.0)
    d = point_capsule_distance(pts, p1, p2, r)
    assert d.max() <= 1e-9
    assert np.linalg.norm(p2 - p1) > 0.5  # along the long axis
    with pytest.raises(ValueError, match="points"):
        fit_enclosing_capsule(np.zeros((1, 3)))
