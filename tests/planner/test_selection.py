"""What a selected trajectory reports: its clearance on the meshes."""

import numpy as np

from hatraj.planner.selection import min_clearance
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
