import dataclasses
from pathlib import Path

import numpy as np

from hatraj.robot.ik import dls_iterations, dls_iterations_reference, solve_ik
from hatraj.robot.kinematics import ee_jacobian, forward_kinematics, manipulability, rotation_angle

ROOT = Path(__file__).resolve().parents[2]


def test_ik_solves_99_percent_of_fk_goals(collision, ik_cfg, rng):
    qs = rng.uniform(-np.pi, np.pi, (2000, 6))
    qs = qs[collision.is_valid(qs)][:150]
    fk = forward_kinematics(collision.chain, qs)
    ok = 0
    for i in range(len(qs)):
        res = solve_ik(collision, fk.ee_pos[i], fk.ee_rot[i], ik_cfg, rng)
        if not res.success:
            continue
        ok += 1
        got = forward_kinematics(collision.chain, res.q)
        assert np.linalg.norm(got.ee_pos - fk.ee_pos[i]) < ik_cfg.position_tol
        assert rotation_angle(got.ee_rot, fk.ee_rot[i]) < ik_cfg.orientation_tol
        assert np.all(np.abs(res.q) <= np.pi)
        assert collision.is_valid(res.q)
    assert ok >= 0.99 * len(qs)


def test_ik_finds_a_valid_goal_where_one_exists_with_a_human_present(collision, params):
    """FK goals of 500 random configurations valid with a drawn human present: a valid
    solution exists for each, and the IK (default ik.*, with its retry batch) finds one for
    >= 99.5 % of them."""
    import sys

    from hatraj.core.config import check_params

    sys.path.insert(0, str(ROOT / "benchmarks"))
    from ik_reach import fk_goals

    p = check_params(params)
    goals = fk_goals(collision, p.scene, 500, seed=3)
    found = 0
    for k, (pos, rot, obs, _) in enumerate(goals):
        res = solve_ik(collision, pos, rot, p.ik, np.random.default_rng(k), obs)
        found += res.success
        if res.success:
            assert collision.is_valid(res.q, obs)
    assert found >= 0.995 * len(goals), found


def test_ik_returns_the_max_manipulability_distinct_solution(collision, ik_cfg, rng):
    q = np.array([0.3, -1.2, 1.3, -1.0, 1.2, 0.4])
    assert collision.is_valid(q)
    fk = forward_kinematics(collision.chain, q)
    res = solve_ik(collision, fk.ee_pos, fk.ee_rot, dataclasses.replace(ik_cfg, attempts=64), rng)
    assert res.success and res.reason == "ok"
    man = manipulability(ee_jacobian(collision.chain, res.solutions))
    assert res.manipulability == man.max() == man[0]
    assert len(res.solutions) >= 2  # a UR5 pose has several IK branches
    d = np.abs(res.solutions[:, None] - res.solutions[None]).max(-1)
    assert (d + np.eye(len(d)) * 10).min() > ik_cfg.dedup_tol


def test_ik_unreachable_goal_reports_reason(collision, ik_cfg, rng):
    res = solve_ik(collision, np.array([3.0, 0.0, 0.5]), np.eye(3), ik_cfg, rng)
    assert not res.success and res.q is None and res.reason == "not_converged"
    assert res.detail.startswith("out of reach")
    # a goal inside an obstacle: converges, but no valid solution
    q = np.array([0.3, -1.2, 1.3, -1.0, 1.2, 0.4])
    fk = forward_kinematics(collision.chain, q)
    obs = np.array([[*fk.ee_pos, *(fk.ee_pos + 0.01), 0.1]])
    res = solve_ik(collision, fk.ee_pos, fk.ee_rot, ik_cfg, rng, obs)
    assert not res.success and res.reason == "no_valid_solution" and res.n_converged > 0
    assert "blocked" in res.detail and "obstacle 0" in res.detail, res.detail


def test_compiled_dls_iterations_equal_the_batched_numpy_ones(collision, ik_cfg, rng):
    """Same converged attempts, the same solutions (to rounding, amplified along the
    iteration), the same errors where converged; near-pi orientation errors included."""
    qs = rng.uniform(-np.pi, np.pi, (40, 6))
    fk = forward_kinematics(collision.chain, qs)
    converged = 0
    for i in range(len(qs)):
        goal_rot = fk.ee_rot[i]
        if i % 4 == 0:  # a goal rotated by ~pi from where most attempts start
            goal_rot = goal_rot @ np.diag([1.0, -1.0, -1.0])
        xi0 = rng.uniform(-np.pi, np.pi, (16, 6))  # the restarts' range (solve_ik's)
        a, ea = dls_iterations(collision, fk.ee_pos[i], goal_rot, xi0, ik_cfg)
        b, eb = dls_iterations_reference(collision, fk.ee_pos[i], goal_rot, xi0, ik_cfg)

        def conv(e):
            pos = np.linalg.norm(e[:, :3], axis=1) < ik_cfg.position_tol
            return pos & (np.linalg.norm(e[:, 3:], axis=1) < ik_cfg.orientation_tol)

        np.testing.assert_array_equal(conv(ea), conv(eb))
        np.testing.assert_allclose(a[conv(ea)], b[conv(eb)], atol=1e-6)
        np.testing.assert_allclose(ea[conv(ea)], eb[conv(eb)], atol=1e-9)
        converged += int(conv(ea).sum())
    assert converged > 100  # most attempts converge: the comparison has substance
