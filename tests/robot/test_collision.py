import numpy as np
import pytest
import torch

from hatraj.robot.collision import REASONS, interpolate_segment
from hatraj.robot.geometry import point_capsule_distance
from hatraj.robot.kinematics import forward_kinematics


def _surface_points(verts, tris, rng, n):
    t = tris[rng.integers(len(tris), size=n)]
    u = rng.random((n, 2))
    flip = u.sum(1) > 1
    u[flip] = 1 - u[flip]
    a, b, c = verts[t[:, 0]], verts[t[:, 1]], verts[t[:, 2]]
    return a + u[:, :1] * (b - a) + u[:, 1:] * (c - a)


def test_capsules_enclose_ur5_collision_meshes(robot, collision, rng):
    """Every vertex and random surface points of every link's collision STL, moved by
    Pinocchio at random q, lie inside that link's fitted world capsules (exactly: the union
    of a link's capsules contains each of its triangles)."""
    caps = collision.caps
    qs = rng.uniform(-np.pi, np.pi, (20, 6))
    for q in qs:
        placements = robot.joint_placements(q)
        p1, p2 = collision.capsules_world(q)
        for link, (joint, verts, tris) in robot.link_meshes.items():
            pts = np.concatenate([verts, _surface_points(verts, tris, rng, 2000)])
            M = placements[joint]
            world = pts @ M.rotation.T + M.translation
            idx = [i for i, n in enumerate(caps.names) if n == link]
            assert idx, link
            d = np.min(
                [point_capsule_distance(world, p1[i], p2[i], caps.radius[i]) for i in idx], axis=0
            )
            assert d.max() <= -collision.cfg.capsule_padding + 1e-9, (link, d.max())


def _tool_world(robot, q):
    """World points of the F/T sensor + plate cylinder at q (tool0 frame, +z), and the
    plate face's centre and normal."""
    from hatraj.robot.geometry import cylinder_points

    pts = cylinder_points(robot.cfg.tool_radius, robot.cfg.tool_length, 1e-3)
    fid = robot.model.getFrameId("tool0")
    M = robot.joint_placements(q)[robot.model.frames[fid].parentJoint]
    M = M * robot.model.frames[fid].placement
    ee, _ = robot.fk(q)
    return pts @ M.rotation.T + M.translation, ee, M.rotation[:, 2]


def test_tool_cover_contains_the_cylinder(robot, collision, rng):
    """Every point of the F/T sensor + plate cylinder lies inside its fast cover, and the
    cover reaches no further than about robot.tool_cover_face in front of the plate."""
    caps = collision.caps
    idx = [i for i, n in enumerate(caps.names) if n == "tool"]
    assert len(idx) == 3 + 2 * robot.cfg.tool_cover_rim
    for q in rng.uniform(-np.pi, np.pi, (5, 6)):
        pts, ee, z = _tool_world(robot, q)
        p1, p2 = collision.capsules_world(q)
        d = np.min([point_capsule_distance(pts, p1[i], p2[i], caps.radius[i]) for i in idx], 0)
        assert d.max() <= 0.0, d.max()
        front = max(float(((e - ee) @ z) + caps.radius[i]) for i in idx for e in (p1[i], p2[i]))
        assert 0.0 < front <= robot.cfg.tool_cover_face + 1e-3, front


def test_tool_cover_distances_bound_the_cylinder(collision, rng):
    """Cover distances never exceed the exact cylinder's separation (no false "valid"); an
    obstacle that penetrates the cylinder penetrates the cover."""
    caps = collision.caps
    idx = np.array([i for i, n in enumerate(caps.names) if n == "tool"])
    checked = 0
    for q in rng.uniform(-np.pi, np.pi, (40, 6)):
        fk = forward_kinematics(collision.chain, q[None])
        ee = fk.ee_pos[0]
        c = ee + rng.normal(scale=0.06, size=3)
        obs = np.r_[c, c + rng.normal(scale=0.05, size=3), 0.03][None]
        exact = collision.exact.pair_distances(q[None], obs)["tool|obstacle 0"][0]
        d = collision.distances(q[None], obs, threshold=1.0).env[0, idx, 0]
        assert d.min() <= max(exact, 0.0) + 1e-9, (d.min(), exact)
        checked += exact < 0.03
    assert checked >= 5  # the obstacles came close


@pytest.mark.parametrize(("gap", "valid"), [(0.015, True), (0.005, False)])
def test_plate_face_clearance_is_decided_on_the_cylinder(robot, collision, rng, gap, valid):
    """An obstacle gap in front of the flat plate: 1.5 cm is valid, 0.5 cm is not (the
    clearance is 1 cm); the old capsule tool's cap refused both."""
    found = 0
    for q in rng.uniform(-np.pi, np.pi, (200, 6)):
        if not collision.is_valid(q):
            continue
        _, ee, z = _tool_world(robot, q)
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
        x /= np.linalg.norm(x)
        c = ee + z * (gap + 0.03)
        obs = np.r_[c - 0.02 * x, c + 0.02 * x, 0.03][None]
        pd = collision.exact.pair_distances(q[None], obs)
        if min(v[0] for k, v in pd.items() if "obstacle" in k) < pd["tool|obstacle 0"][0]:
            continue  # another link is closer than the plate
        assert pd["tool|obstacle 0"][0] == pytest.approx(gap, abs=1e-6)
        assert bool(collision.is_valid(q, obs)) is valid
        found += 1
        if found == 3:
            break
    assert found == 3


def test_self_pairs_are_non_adjacent_and_respect_srdf(robot, collision):
    caps = collision.caps
    names = caps.names
    pairs = {frozenset((names[i], names[j])) for i, j in caps.self_pairs}
    assert frozenset(("base_link", "shoulder_link")) not in pairs
    assert frozenset(("upper_arm_link", "forearm_link")) not in pairs  # adjacent
    assert frozenset(("wrist_1_link", "wrist_3_link")) not in pairs  # SRDF
    assert frozenset(("base_link", "forearm_link")) in pairs
    assert frozenset(("forearm_link", "tool")) in pairs
    for i, j in caps.self_pairs:
        assert abs(caps.joint[i] - caps.joint[j]) >= 2


def test_validity_reasons(collision):
    up = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])  # arm straight up
    assert collision.is_valid(up)
    bad_lim = up.copy()
    bad_lim[0] = collision.upper[0] + 0.1  # the URDF's limits (ur5_robot.urdf: 2 pi)
    assert REASONS[collision.invalid_reason(bad_lim)] == "joint_limits"
    past_pi = up.copy()
    past_pi[0] = 3.3  # inside the UR5's +-2 pi: the base turned on past pi is valid
    assert collision.is_valid(past_pi)
    # forearm folded onto the upper arm: self-collision
    folded = np.array([0.0, -np.pi / 2, np.pi, 0.0, 0.0, 0.0])
    assert REASONS[collision.invalid_reason(folded)] == "self"
    # arm pointing down through the table
    down = np.array([0.0, np.pi / 2, 0.0, 0.0, 0.0, 0.0])
    assert REASONS[collision.invalid_reason(down)] == "floor"
    # an obstacle at the elbow
    fk = forward_kinematics(collision.chain, up)
    elbow = fk.joint_pos[3]
    obs = np.array([[*elbow, *(elbow + [0.1, 0.0, 0.0]), 0.05]])
    assert REASONS[collision.invalid_reason(up, obs)] == "environment"
    batch = collision.is_valid(np.stack([up, folded, down]))
    assert batch.tolist() == [True, False, False]


def test_segment_check_catches_mid_segment_collision(collision):
    up = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
    a, b = up.copy(), up.copy()
    a[0], b[0] = -1.0, 1.0  # sweep the base joint through an obstacle at azimuth 0
    fk = forward_kinematics(collision.chain, up)
    top = fk.ee_pos
    obs = np.array([[*(top + [0.0, 0.0, -0.3]), *(top + [0.0, 0.0, 0.3]), 0.03]])
    assert collision.is_valid(a, obs) and collision.is_valid(b, obs)
    assert not collision.is_segment_valid(a, b, obs)
    assert REASONS[collision.segment_reason(a, b, obs)] == "environment"
    qs = interpolate_segment(a, b, collision.cfg.resolution)
    assert np.abs(np.diff(qs, axis=0)).max() <= collision.cfg.resolution + 1e-12
    traj = np.stack([a, up, b])
    assert REASONS[collision.trajectory_reason(traj, obs)] == "environment"
    assert collision.trajectories_valid(traj[None]).tolist() == [True]
    assert collision.trajectories_valid(traj[None], obs).tolist() == [False]


def test_cost_torch_matches_numpy_masks_padding_and_descends(collision):
    up = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
    fk = forward_kinematics(collision.chain, up)
    elbow = fk.joint_pos[3]
    obs = np.array([[*(elbow + [0.12, -0.2, 0.0]), *(elbow + [0.12, 0.2, 0.0]), 0.05]])
    far = np.array([[5.0, 5.0, 5.0, 5.0, 5.0, 6.0, 0.1]])
    c_np = collision.cost(up, obs)
    assert c_np > 0
    assert collision.cost(up, far) == pytest.approx(collision.cost(up, None))
    q = torch.tensor(np.stack([up, up]), requires_grad=True)  # [B=2, 6]
    padded = torch.tensor(np.stack([np.concatenate([obs, far]), np.concatenate([obs, obs])]))
    mask = torch.tensor([[True, False], [True, False]])
    c = collision.cost(q, padded, mask)
    np.testing.assert_allclose(c.detach().numpy(), [c_np, c_np], rtol=1e-10)
    c.sum().backward()
    assert torch.isfinite(q.grad).all()
    with torch.no_grad():
        q2 = q - 0.5 * q.grad / q.grad.norm()
    assert (collision.cost(q2, padded, mask) < c.detach()).all()
    # batched over [batch, horizon, 6] with per-batch obstacles [batch, 1, N, 7]
    traj = torch.tensor(np.tile(up, (2, 4, 1)))
    ct = collision.cost(traj, padded[:, None], mask[:, None])
    assert ct.shape == (2, 4)


def _dense_cost(collision, q, obstacles, mask):
    """Reference C(q): every capsule pair measured (no broad phase); the environment pairs
    by plain loops, each the larger of the fine and the link's coarse capsule distance
    (both lower bounds of the mesh distance)."""
    from hatraj.robot.geometry import capsule_distance
    from hatraj.robot.kinematics import forward_kinematics as fk_torch

    mg = collision.cfg.cost_margin
    c = collision.caps
    p1, p2 = collision.capsules_world(q)  # [B, T, C, 3]
    cp1, cp2 = collision._coarse_world(q, fk_torch(collision.chain, q))  # [B, T, L, 3]
    r = torch.as_tensor(c.radius, dtype=q.dtype)
    cr = torch.as_tensor(c.coarse_radius, dtype=q.dtype)
    d = collision.distances(q, obstacles[:, None], mask[:, None], threshold=1e9)
    total = collision.cfg.self_weight * (mg - d.self).clamp(min=0).pow(2).sum(-1)
    total = total + collision.cfg.floor_weight * (mg - d.floor).clamp(min=0).pow(2).sum(-1)
    for b in range(q.shape[0]):
        for n in range(obstacles.shape[1]):
            if not mask[b, n]:
                continue
            o = obstacles[b, n]
            for k in range(p1.shape[2]):
                fine = capsule_distance(p1[b, :, k], p2[b, :, k], r[k], o[:3], o[3:6], o[6])
                L = int(c.link[k])
                coarse = capsule_distance(cp1[b, :, L], cp2[b, :, L], cr[L], o[:3], o[3:6], o[6])
                dist = torch.maximum(fine, coarse)
                total[b] = total[b] + (mg - dist).clamp(min=0).pow(2)
    return total


def test_broad_phase_cost_and_gradient_equal_the_dense_reference(collision):
    """The guidance cost with its broad phase and flat gathers equals (values and gradients)
    an all-pairs evaluation, on trajectories that touch, graze and pass parallel to
    obstacles (float64: the comparison is exact up to rounding)."""
    g = torch.Generator().manual_seed(0)
    up = torch.tensor([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0], dtype=torch.float64)
    q = up + 0.3 * torch.randn(3, 12, 6, generator=g, dtype=torch.float64)
    fk = forward_kinematics(collision.chain, up.numpy())
    elbow, wrist = fk.joint_pos[3], fk.joint_pos[5]
    link = wrist - elbow
    obs = torch.tensor(
        np.array(
            [
                [*(elbow + [0.0, 0.0, 0.08]), *(wrist + [0.0, 0.0, 0.08]), 0.04],  # parallel
                [*(elbow + [0.1, -0.3, 0.0]), *(elbow + [0.1, 0.3, 0.0]), 0.06],  # crossing
                [*(wrist + 0.5 * link), *(wrist + 0.5 * link + [0, 0, 0.1]), 0.02],
                [5.0, 5.0, 5.0, 5.0, 5.0, 6.0, 0.1],  # padding
            ]
        ),
        dtype=torch.float64,
    ).expand(3, 4, 7)
    mask = torch.tensor([[True, True, True, False], [True, False, True, False], [True] * 4])
    qa = q.clone().requires_grad_(True)
    qb = q.clone().requires_grad_(True)
    fast = collision.cost(qa, obs[:, None], mask[:, None])
    ref = _dense_cost(collision, qb, obs, mask)
    assert (fast > 0).any()  # configurations inside the margin
    # ... and pairs the broad phase skipped (their coarse bound stands in)
    dq = q.detach()
    skipped = collision.distances(dq, obs[:, None], mask[:, None]).self
    assert (skipped != collision.distances(dq, obs[:, None], mask[:, None], 1e9).self).any()
    torch.testing.assert_close(fast, ref, rtol=1e-10, atol=1e-12)
    (ga,) = torch.autograd.grad(fast.sum(), qa)
    (gb,) = torch.autograd.grad(ref.sum(), qb)
    torch.testing.assert_close(ga, gb, rtol=1e-9, atol=1e-12)
    # the numpy path gives the same values
    np.testing.assert_allclose(
        collision.cost(q.numpy(), obs.numpy()[:, None], mask.numpy()[:, None]),
        fast.detach().numpy(),
        rtol=1e-10,
        atol=1e-12,
    )


def test_the_table_distance_turns_with_the_shoulder_past_pi(collision, rng):
    """ur5_robot.urdf lets the shoulder lift turn to +-2 pi: its tabulated upper-arm height is
    2 pi-periodic, so a configuration and the same one with q2 turned a full circle get the
    same table distances (numpy, torch and the compiled check) and the same verdict."""
    q = rng.uniform(-np.pi, np.pi, (64, 6))
    turned = q.copy()
    turned[:, 1] += np.where(q[:, 1] < 0, 2 * np.pi, -2 * np.pi)
    assert np.all((turned >= collision.lower) & (turned <= collision.upper))
    a, b = collision.distances(q).floor, collision.distances(turned).floor
    np.testing.assert_allclose(a, b, atol=1e-9)
    tq = torch.as_tensor(turned, dtype=torch.float64)
    np.testing.assert_allclose(collision.distances(tq).floor.numpy(), a, atol=1e-9)
    for i in range(len(q)):
        fa = collision.fast.distances(q[i], None, 0.05)[2]
        fb = collision.fast.distances(turned[i], None, 0.05)[2]
        np.testing.assert_allclose(fa, fb, atol=1e-9)
    np.testing.assert_array_equal(collision.invalid_reason(q), collision.invalid_reason(turned))
