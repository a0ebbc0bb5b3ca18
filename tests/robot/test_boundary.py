"""One verdict near every boundary: every stage's check of a configuration agrees."""

import numpy as np
import pytest

from hatraj.data.ompl_planning import plan_path, reseed_ompl
from hatraj.data.scene import sample_human
from hatraj.execution.time_law import Motion, executed_valid
from hatraj.robot.boundary import BOUNDARIES, boundary_of, config_near
from hatraj.robot.escape import margin_escape


def _at_rest(q):
    z = np.zeros((2, 6))
    return Motion(np.array([0.0, 0.1]), np.stack([q, q]), z, z, {}, 10.0, 1.0, False)


@pytest.mark.slow
def test_every_stage_gives_one_verdict_near_every_boundary(collision, scene_cfg, rng):
    """Configurations 4-20 mm (on the meshes) from the table, the robot itself, a human and
    the tool: the per-configuration check (IK filtering, OMPL's states, start sampling), the
    start check (the meshes' distance), the strict path verdict (candidates, generate,
    replanning), the time law's executed-sample check and OMPL's own start test agree,
    inside and outside the clearance."""
    reseed_ompl(0)  # OMPL's draws as in a fresh process, whatever ran before in this one
    human = sample_human(scene_cfg, rng)["capsules"]
    tol = collision.cfg.clearance
    seen = set()
    for kind in BOUNDARIES:
        for d in (0.004, 0.0095, 0.0105, 0.02):
            q = config_near(collision, human, kind, d, rng, box=collision.box(np.pi))
            assert q is not None, (kind, d)
            v = collision.exact.check(q[None], human, clearance=0.05)
            assert boundary_of(v.closest[0]) == kind and d <= v.distance[0] < d + 1e-4
            start_ok = bool(v.distance[0] >= tol)  # the planner's start check
            per_config = bool(collision.is_valid(q, human))
            path = bool(collision.trajectories_verdict(np.stack([q, q])[None], human)[0] < 0)
            executed = executed_valid(collision, _at_rest(q), human)
            mesh = bool(collision.exact.verdict(q[None], human)[0] < 0)
            ompl = plan_path(
                collision, human, q, q, "rrtconnect", 200, 0.0, 0.3, False, False, True
            )
            assert start_ok == per_config == path == executed == mesh == (ompl.reason == "ok"), (
                kind, d, start_ok, per_config, path, executed, mesh, ompl.reason,
            )  # fmt: skip
            seen.add((kind, start_ok))
    assert seen == {(k, ok) for k in BOUNDARIES for ok in (True, False)}


def test_a_start_inside_the_margin_is_left_without_closing_in(collision, rng):
    """``margin_escape``: from a start 3 mm from the table, a straight move that the strict
    path verdict accepts (it never closes in, then stays out), ending strictly valid; a
    valid start is its own way out; a start in contact has none."""
    q = config_near(collision, None, "table", 0.003, rng)
    assert q is not None and not collision.is_valid(q)
    out = margin_escape(collision, q, None, (0.05, 0.1, 0.2, 0.4), 16, rng)
    assert out is not None and out.shape == (2, 6)
    np.testing.assert_array_equal(out[0], q)
    assert collision.is_valid(out[1])
    assert collision.trajectories_verdict(out[None], None)[0] == -1
    valid = config_near(collision, None, "table", 0.02, rng)
    np.testing.assert_array_equal(
        margin_escape(collision, valid, None, (0.1,), 4, rng), valid[None]
    )
    inside = valid.copy()
    inside[1] = 0.6  # shoulder lift down through the table top
    assert collision.exact.check(inside[None], None, clearance=0.0).reason[0] >= 0
    assert margin_escape(collision, inside, None, (0.05,), 4, rng) is None
