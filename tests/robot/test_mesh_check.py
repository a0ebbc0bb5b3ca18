"""The exact mesh check (coal) and the conservativeness of the fitted capsules."""

import numpy as np
import pinocchio as pin
import pytest

from hatraj.robot.collision import REASONS
from hatraj.robot.kinematics import forward_kinematics


def _fast_link_distances(collision, mesh, q, obstacles=None):
    """Capsule lower bounds per mesh pair name, like MeshChecker.pair_distances."""
    d = collision.distances(q, obstacles)
    c = collision.caps
    out = {}
    for p, (i, j) in enumerate(c.self_pairs):
        k = f"{c.names[i]}|{c.names[j]}"
        out[k] = np.minimum(out.get(k, np.inf), d.self[:, p])
    if obstacles is not None:
        for ci, name in enumerate(c.names):
            for k in range(len(obstacles)):
                key = f"{name}|obstacle {k}"
                out[key] = np.minimum(out.get(key, np.inf), d.env[:, ci, k])
    return out


def _near_contact(collision, mesh, rng, n):
    """Configurations whose smallest mesh self distance is below 3 cm (found by sampling)."""
    out = []
    while len(out) < n:
        q = rng.uniform(-np.pi, np.pi, (64, 6))
        pd = mesh.pair_distances(q)
        dmin = np.min(np.stack([v for k, v in pd.items() if "table" not in k]), axis=0)
        out += list(q[(dmin > 0) & (dmin < 0.03)])
    return np.asarray(out[:n])


def _beside_the_wrist(collision, rng):
    """An obstacle beside the wrist at q = 0, and random plus near-self-contact
    configurations ``[80, 6]``."""
    fk = forward_kinematics(collision.chain, np.zeros(6))
    obs = np.array(
        [[*(fk.joint_pos[4] + [0.1, 0.0, 0.0]), *(fk.joint_pos[4] + [0.1, 0.3, 0]), 0.05]]
    )
    q = np.concatenate(
        [rng.uniform(-np.pi, np.pi, (60, 6)), _near_contact(collision, collision.exact, rng, 20)]
    )
    return obs, q


def test_capsule_distances_never_exceed_mesh_distances(collision, rng):
    mesh = collision.exact
    obs, q = _beside_the_wrist(collision, rng)
    exact = mesh.pair_distances(q, obs)
    fast = _fast_link_distances(collision, mesh, q, obs)
    for key, lb in fast.items():
        assert (lb <= exact[key] + 1e-9).all(), key
    # no false "valid": what the capsules accept, the meshes accept
    ok = collision.is_valid(q, obs)
    dmin = np.min(np.stack(list(exact.values())), axis=0)
    assert not (ok & (dmin < collision.cfg.clearance)).any()


def test_exact_check_agrees_with_pinocchio_geometry_distances(collision, robot, rng):
    """MeshChecker against Pinocchio's own coal wrapper (computeDistances on the URDF
    collision model), for every mesh self pair, to 1 mm."""
    mesh = collision.exact
    gm = robot.collision_model.copy()
    names = [robot.model.frames[g.parentFrame].name for g in gm.geometryObjects]
    wanted = [k for k in mesh.pair_distances(np.zeros((1, 6))) if "obstacle" not in k]
    pairs = {}
    for key in wanted:
        a, b = key.split("|")
        if "tool" in (a, b) or b == "table":
            continue
        pairs[key] = len(pairs)
        gm.addCollisionPair(pin.CollisionPair(names.index(a), names.index(b)))
    gd = pin.GeometryData(gm)
    q = rng.uniform(-np.pi, np.pi, (25, 6))
    exact = mesh.pair_distances(q)
    for m in range(len(q)):
        pin.computeDistances(robot.model, robot.data, gm, gd, q[m])
        for key, p in pairs.items():
            ref = gd.distanceResults[p].min_distance
            assert exact[key][m] == pytest.approx(ref, abs=1e-3), key


def test_exact_verdict_matches_full_mesh_distances(collision, rng):
    mesh = collision.exact
    q = rng.uniform(-np.pi, np.pi, (80, 6))
    full = np.min(np.stack(list(mesh.pair_distances(q).values())), axis=0)
    v = mesh.check(q)
    assert ((v.reason < 0) == (full >= collision.cfg.clearance)).all()
    # the capsules reject more, never less
    assert not (collision.is_valid(q) & (v.reason >= 0)).any()


def test_lift_floor_table_is_a_lower_bound_of_the_upper_arm_mesh_height(collision, rng):
    mesh = collision.exact
    q = rng.uniform(-np.pi, np.pi, (200, 6))
    exact = mesh.pair_distances(q)["upper_arm_link|table"]
    tab = collision._lift_floor(q)[:, 0]
    assert (tab <= exact + 1e-9).all()
    above = exact > 0  # coal's depth below a half-space is not a signed distance
    assert above.sum() > 50
    assert np.max((exact - tab)[above]) < 0.1 * collision.cfg.mesh_max_edge + 1e-6  # tight


def _obstacle_at_distance(collision, q, target):
    """A small obstacle capsule whose mesh distance to the robot at ``q`` is ``target``."""
    fk = forward_kinematics(collision.chain, q)
    p, z = fk.ee_pos, fk.ee_rot[:, 2]
    lo, hi = 0.0, 0.5
    for _ in range(40):
        t = 0.5 * (lo + hi)
        c = p + t * z
        obs = np.array([[*c, *(c + [0.0, 0.0, 1e-3]), 0.02]])
        d = min(
            v[0] for k, v in collision.exact.pair_distances(q[None], obs).items() if "obst" in k
        )
        lo, hi = (t, hi) if d < target else (lo, t)
    return obs


def test_start_inside_the_margin_may_be_left_but_not_kept(collision):
    """A path out of a start inside the clearance margin is accepted while its clearance
    never decreases and it never re-enters; one that grazes closer on the way out, stays,
    comes back or starts in contact is not."""
    up = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
    obs = _obstacle_at_distance(collision, up, 0.5 * collision.cfg.clearance)
    v = collision.exact.check(up[None], obs)
    assert REASONS[v.reason[0]] == "environment" and 0 < v.distance[0] < 0.01
    away = up.copy()
    away[1] += 0.3  # lift the arm off the obstacle
    leaves = np.linspace(up, away, 16)[None]
    assert collision.trajectories_verdict(leaves, obs).tolist() == [-1]
    swing = up.copy()
    swing[0] += 0.6  # swing the base: the tool grazes the obstacle closer before it is clear
    dense = collision.densify(np.linspace(up, swing, 16)[None])[0]
    d = collision.exact.check(dense, obs).distance
    assert d[1:8].min() < d[0] - collision.cfg.margin_slack  # it closes in, then leaves
    assert collision.trajectories_verdict(np.linspace(up, swing, 16)[None], obs)[0] == 1
    stays = np.repeat(up[None, None], 16, axis=1)
    assert collision.trajectories_verdict(stays, obs).tolist() == [REASONS.index("environment")]
    back = np.concatenate([leaves[0], leaves[0][::-1]])[None]  # leaves, then re-enters
    assert collision.trajectories_verdict(back, obs)[0] == REASONS.index("environment")
    touching = _obstacle_at_distance(collision, up, -0.005)
    assert collision.trajectories_verdict(leaves, touching)[0] >= 0


def test_every_capsule_failure_is_re_decided_on_the_meshes(collision, rng):
    """The one verdict: the per-configuration check (OMPL, IK, start sampling) accepts
    exactly the configurations the meshes keep ``collision.clearance`` from everything, on
    random and near-contact configurations, alone or in a batch; the capsules alone
    (``exact_check: false``) accept a subset."""
    import dataclasses

    from hatraj.robot.collision import CollisionModel

    caps_only = CollisionModel(
        collision.robot, dataclasses.replace(collision.cfg, exact_check=False), collision.caps
    )
    q = np.concatenate(
        [rng.uniform(-np.pi, np.pi, (300, 6)), _near_contact(collision, collision.exact, rng, 40)]
    )
    full = np.min(np.stack(list(collision.exact.pair_distances(q).values())), axis=0)
    mesh_ok = full >= collision.cfg.clearance
    ok, ok_caps = collision.is_valid(q), caps_only.is_valid(q)
    np.testing.assert_array_equal(ok, mesh_ok)
    assert not (ok_caps & ~mesh_ok).any() and ok.sum() > ok_caps.sum()
    m = int(np.nonzero(ok & ~ok_caps)[0][0])  # a single configuration: the same verdict
    assert collision.is_valid(q[m]) is True and caps_only.is_valid(q[m]) is False
    assert collision.invalid_reason(q[m]) == -1
    # the validity-only mesh verdict is the full mesh check's
    np.testing.assert_array_equal(
        collision.exact.verdict(q) < 0, collision.exact.check(q).reason < 0
    )


def _verdict_all_at_once(collision, traj, obs):
    """The strict verdict from every configuration's mesh verdict (no early exit)."""
    dense = collision.densify(traj[None])[0]
    v = collision.exact.check(dense, obs)
    bad = v.reason >= 0
    if not bad.any():
        return -1
    clear = np.nonzero(~bad)[0]
    end = clear[0] if len(clear) else len(bad)
    d = v.distance[:end]
    before = np.concatenate([[-np.inf], d[:-1]])
    run_ok = (v.reason[:end] > 0) & (d > 0.0) & (d >= before - collision.cfg.margin_slack)
    if not run_ok.all():
        return int(v.reason[np.nonzero(~run_ok)[0][0]])
    if not len(clear):  # never leaves the margin
        return int(v.reason[0])
    bad[:end] = False
    idx = np.nonzero(bad)[0]
    return int(v.reason[idx[0]]) if len(idx) else -1


def test_early_exit_path_verdict_equals_the_verdict_of_every_configuration(collision, rng):
    up = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
    obs = _obstacle_at_distance(collision, up, 0.5 * collision.cfg.clearance)
    away, swing = up.copy(), up.copy()
    away[1] += 0.3
    swing[0] += 0.6
    paths = [np.linspace(up, away, 16), np.linspace(up, swing, 16), np.repeat(up[None], 16, 0)]
    for k in (1, 2, 3, 5, 9, 12):  # k small steps out of the margin, then a swing back into
        # it: the closing-in found in the first few or a later run of the margin's checks
        out = np.linspace(up, up + np.array([0.0, 0.002 * k, 0, 0, 0, 0]), k + 1)
        paths.append(np.concatenate([out, np.linspace(out[-1], swing, 16 - k)[1:]]))
    for _ in range(12):  # random paths, many longer than one chunk when densified
        a, b = rng.uniform(-np.pi, np.pi, (2, 6))
        mid = 0.5 * (a + b) + rng.normal(0, 0.5, 6)
        paths.append(np.concatenate([np.linspace(a, mid, 8), np.linspace(mid, b, 9)[1:]]))
    got = collision.trajectories_verdict(np.stack(paths), obs)
    want = [_verdict_all_at_once(collision, p, obs) for p in paths]
    assert got.tolist() == want
    assert -1 in want and any(w > 0 for w in want)  # both verdicts are exercised


def test_validity_only_path_verdict_agrees_with_the_first_failure_verdict(collision, rng):
    """``first=False`` (closest configurations first) gives the same valid / invalid verdict
    as the in-order verdict, on paths near a human and random ones."""
    up = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
    obs = _obstacle_at_distance(collision, up, 1.5 * collision.cfg.clearance)
    paths = []
    for _ in range(16):
        a = up + rng.normal(0, 0.3, 6)
        b = rng.uniform(-np.pi, np.pi, 6)
        mid = 0.5 * (a + b) + rng.normal(0, 0.4, 6)
        paths.append(np.concatenate([np.linspace(a, mid, 8), np.linspace(mid, b, 9)[1:]]))
    first = collision.trajectories_verdict(np.stack(paths), obs)
    quick = collision.trajectories_verdict(np.stack(paths), obs, first=False)
    assert ((first < 0) == (quick < 0)).all()
    assert (first < 0).any() and (first >= 0).any()


def test_hull_bounds_and_vertex_table_distances_keep_the_mesh_values(collision, rng):
    """Below the clearance asked for, every configuration's reported distance is the smallest
    mesh distance of its pairs (hull lower bounds and lowest-vertex table heights are used
    only where they prove it above); above it, a bound of at least that clearance."""
    mesh = collision.exact
    obs, q = _beside_the_wrist(collision, rng)
    full = np.min(np.stack(list(mesh.pair_distances(q, obs).values())), axis=0)
    for tol in (collision.cfg.clearance, 0.05):
        v = mesh.check(q, obs, clearance=tol)
        below = full < tol
        assert below.any()
        np.testing.assert_allclose(v.distance[below], full[below], atol=1e-9)
        assert (v.distance[~below] >= tol - 1e-9).all()
        assert ((v.reason >= 0) == below).all()


def test_margin_check_keeps_the_reasons_and_the_distances_below_the_clearance(collision, rng):
    """``margin_check`` (pairs whose bound cannot beat the smallest distance only tested
    against the clearance) gives :meth:`check`'s reason everywhere and its distance wherever
    that is below the clearance, on configurations near the robot itself, an obstacle and the
    table."""
    mesh = collision.exact
    obs, q = _beside_the_wrist(collision, rng)
    low = q.copy()
    low[:, 1] = rng.uniform(-0.3, 0.3, len(q))  # the arm lowered toward the table
    wrist = rng.normal(0.0, 0.15, (40, 6))  # about q = 0: the wrist at the obstacle
    q = np.concatenate([q, low, wrist])
    full = mesh.check(q, obs)
    fast = mesh.margin_check(q, obs)
    assert fast.reason.tolist() == full.reason.tolist()
    below = full.distance < collision.cfg.clearance
    assert below.sum() > 10 and (full.reason[below] > 0).all()
    np.testing.assert_array_equal(fast.distance[below], full.distance[below])
    assert (fast.distance[~below] >= collision.cfg.clearance).all()
    assert {r for r in full.reason.tolist()} >= {1, 2, 3}  # every kind of pair exercised


def test_the_hull_prefilter_keeps_the_verdict_of_the_meshes_at_the_clearance(collision, rng):
    """:meth:`MeshChecker.verdict` tests a pair on the meshes' convex hulls first (a pair
    they clear is clear on the meshes): its verdict is still the full mesh distances' one,
    on configurations a hair either side of the clearance from the robot itself, the tool
    and an obstacle, where the hulls clear some pairs and not others."""
    from hatraj.robot.boundary import config_near

    mesh = collision.exact
    obs, q = _beside_the_wrist(collision, rng)
    tol = collision.cfg.clearance
    near = [
        config_near(collision, obs, kind, tol + side * 2e-4, rng)
        for kind in ("self", "tool", "human")
        for side in (-1, 1)
    ]
    q = np.concatenate([q, np.asarray([c for c in near if c is not None])])
    full = np.min(np.stack(list(mesh.pair_distances(q, obs).values())), axis=0)
    v = mesh.verdict(q, obs)
    assert ((v < 0) == (full >= tol)).all()
    assert ((full > tol - 1e-3) & (full < tol + 1e-3)).sum() >= 4  # the ones at the clearance
    hulls = mesh.hulls
    try:  # the meshes alone: the same verdict
        mesh.hulls = [None] * len(hulls)
        assert ((mesh.verdict(q, obs) < 0) == (v < 0)).all()
    finally:
        mesh.hulls = hulls


def test_the_capsule_bounds_per_link_pair_are_the_smallest_capsule_distance_of_the_pair(
    collision, rng
):
    """The per-link-pair lower bounds (one gather and ``reduceat`` per kind of pair) equal
    the smallest of the pair's capsule distances, computed pair by pair, and a link pair
    without a measured capsule keeps the 'not measured' value."""
    from hatraj.robot.mesh_check import _BIG, Distances

    mesh = collision.exact
    obs, q = _beside_the_wrist(collision, rng)
    cfg = collision.cfg
    d = Distances(*collision.fast.distances(q, obs, max(cfg.clearance, cfg.cost_margin)))
    env, self_lb, floor = mesh._lower_bounds(q, obs, d)
    for lb, values, group in (
        (env, d.env, mesh._cap_link),
        (self_lb, d.self, mesh._self_pair_id),
        (floor, d.floor, mesh._floor_cap_link),
    ):
        want = np.full_like(lb, _BIG)
        for k, g in enumerate(group):
            want[:, g] = np.minimum(want[:, g], values[:, k])
        np.testing.assert_array_equal(lb, want)
    assert (floor == _BIG).any()  # the base and shoulder: never measured against the table


def test_the_smallest_distance_of_a_path_is_the_exhaustive_minimum_of_its_mesh_distances(
    collision, rng
):
    """``min_distance`` (branch and bound over configuration and pair, hulls before meshes)
    is the smallest of every configuration's every pair's mesh distance wherever that is
    below the bound asked for, and at least the bound elsewhere."""
    mesh = collision.exact
    obs, q = _beside_the_wrist(collision, rng)
    full = np.stack(list(mesh.pair_distances(q, obs).values()))  # [pairs, M]
    for rows in (np.arange(len(q)), np.arange(len(q))[::7], np.arange(3)):
        want = float(full[:, rows].min())
        for below in (0.005, collision.cfg.clearance, 0.05, 0.3):
            got = mesh.min_distance(q[rows], obs, below)
            if want < below:
                assert got == pytest.approx(want, abs=1e-12)
            else:
                assert got >= below


def test_a_start_s_remembered_verdict_is_its_own_obstacle_set_s(collision, rng):
    """A start the capsules do not clear is asked on the meshes once per start and obstacle
    set: paths out of it keep every-configuration verdicts as the obstacle set changes
    under the same start (clear on the meshes, inside the margin, clear again)."""
    up = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
    tol = collision.cfg.clearance
    near = _obstacle_at_distance(collision, up, 1.02 * tol)  # capsules fail, meshes clear
    inside = _obstacle_at_distance(collision, up, 0.5 * tol)
    assert collision.fast.reasons(up[None], near)[0][0] > 0
    assert collision.exact.verdict(up[None], near)[0] < 0
    back, swing = up.copy(), up.copy()
    back[1] -= 0.3  # toward the obstacle first
    swing[0] += 0.6
    paths = np.stack([np.linspace(up, back, 16), np.linspace(up, swing, 16)])
    for obs in (near, inside, near, inside):
        for first in (True, False):
            got = collision.trajectories_verdict(paths, obs, first=first)
            want = [_verdict_all_at_once(collision, p, obs) for p in paths]
            assert (got >= 0).tolist() == [w >= 0 for w in want]
            if first:
                assert got.tolist() == want
