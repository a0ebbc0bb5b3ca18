"""What a selected trajectory reports: its clearance on the meshes."""

import numpy as np
import pytest

from hatraj.planner.selection import min_clearance, path_clearance
from hatraj.robot.kinematics import forward_kinematics
from tests.robot.test_mesh_check import _near_contact


def test_min_clearance_is_exact_below_the_margin_and_a_bound_above(collision, rng):
    mesh = collision.exact
    q = np.concatenate(
        [rng.uniform(-np.pi, np.pi, (40, 6)), _near_contact(collision, mesh, rng, 20)]
    )
    full = np.min(np.stack(list(mesh.pair_distances(q).values())), axis=0)
    below = collision.cfg.cost_margin
    got = min_clearance(collision, q)
    near = full < below
    assert near.sum() >= 20
    np.testing.assert_allclose(got[near], full[near], atol=1e-9)
    assert (got[~near] >= below - 1e-12).all() and (got[~near] <= full[~near] + 1e-9).all()


def test_path_clearance_is_the_exhaustive_minimum(collision, rng):
    """Branch and bound over the capsule bounds gives min_clearance's minimum exactly, on
    paths far from, near and into obstacles and the robot itself."""
    mesh = collision.exact
    near = _near_contact(collision, mesh, rng, 12)
    fk = forward_kinematics(collision.chain, near[:1])
    elbow = fk.joint_pos[0, 3]
    obstacles = [
        None,
        np.array([[*(elbow + [0.05, 0, 0]), *(elbow + [0.05, 0.2, 0]), 0.03]]),  # grazing
        np.array([[*(elbow + [0.5, 0, 0]), *(elbow + [0.5, 0.2, 0]), 0.03]]),  # far
    ]
    q = rng.uniform(-np.pi, np.pi, (400, 6))
    free = q[collision.clearance(q) > collision.cfg.clearance][:3]  # valid configurations
    paths = [np.stack([a, b]) for a, b in zip(near[::2], near[1::2])]  # through contact
    paths += [np.stack([a, a + 0.05]) for a in near[:3]]  # along a near contact
    paths += [np.stack([a, a + 0.05]) for a in free]
    values = []
    for obs in obstacles:
        for k, traj in enumerate(paths):
            path = collision.densify(traj[None])[0]
            want = float(min_clearance(collision, path, obs).min())
            got = path_clearance(collision, path, obs)
            assert got == pytest.approx(want, abs=1e-12), (k, obs)
            values.append(got)
    assert min(values) < 0 < collision.cfg.clearance < max(values)
