"""The compiled per-configuration verdicts equal the batched numpy ones."""

import numpy as np

from hatraj.data.scene import sample_human
from hatraj.robot.kinematics import forward_kinematics
from tests.robot.test_mesh_check import _near_contact


def _configurations(collision, rng):
    q = rng.uniform(-np.pi, np.pi, (600, 6))
    q[:50] *= 1.05  # some beyond the joint limits
    return np.concatenate([q, _near_contact(collision, collision.exact, rng, 40)])


def test_fast_verdicts_equal_the_numpy_verdicts(collision, scene_cfg, rng):
    q = _configurations(collision, rng)
    fk = forward_kinematics(collision.chain, q[-1:])
    wrist = fk.joint_pos[0, 5]
    grazing = np.array([[*(wrist + [0.06, 0, 0]), *(wrist + [0.06, 0.2, 0.1]), 0.03]])
    seen = set()
    for obs in (None, grazing, sample_human(scene_cfg, rng)["capsules"]):
        fast, fast_near = collision.fast.reasons(q, obs)
        ref, ref_near = collision.reference_reason(q, obs)
        np.testing.assert_array_equal(fast, ref)
        np.testing.assert_array_equal(fast_near, ref_near)
        seen |= set(ref.tolist())
        seen |= {"near"} if ref_near.any() else set()
    assert seen == {-1, 0, 1, 2, 3, "near"}  # every verdict, and near misses, exercised


def test_first_failure_along_a_path_is_the_batched_one(collision, rng):
    """``first_only``: the first failing configuration and its reason match the full
    verdict; nothing after it is reported valid."""
    q = _configurations(collision, rng)
    failing = 0
    for k in range(0, 40, 2):
        a, b = q[-40 + k], q[-39 + k]
        path = np.linspace(a, b, 25)
        full = collision.invalid_reason(path)
        first = collision.invalid_reason(path, first_only=True)
        bad_full, bad_first = np.nonzero(full >= 0)[0], np.nonzero(first >= 0)[0]
        assert (len(bad_full) > 0) == (len(bad_first) > 0)
        if len(bad_full):
            assert bad_first[0] == bad_full[0] and first[bad_first[0]] == full[bad_full[0]]
            assert (first[bad_first[0] :] >= 0).all()
            failing += 1
    assert 0 < failing < 20  # paths that fail and paths that do not


def test_single_configuration_validity_matches_the_batch(collision, rng):
    q = _configurations(collision, rng)[:200]
    batch = collision.is_valid(q)
    assert [collision.is_valid(x) for x in q] == batch.tolist()


def test_compiled_distances_equal_the_numpy_distances(collision, scene_cfg, rng):
    q = _configurations(collision, rng)
    for obs in (None, sample_human(scene_cfg, rng)["capsules"]):
        for thr in (collision.cfg.clearance, 0.05):
            ref = collision.distances(q, obs, threshold=thr)
            env, slf, flr = collision.fast.distances(q, obs, thr)
            np.testing.assert_allclose(env, ref.env, atol=1e-12)
            np.testing.assert_allclose(slf, ref.self, atol=1e-12)
            np.testing.assert_allclose(flr, ref.floor, atol=1e-12)
        reason, low = collision.fast.lower_bounds(q, obs, fine_below=0.05)
        ref = collision.distances(q, obs, threshold=0.05)
        parts = [ref.self.min(-1), ref.floor.min(-1)]
        if ref.env.shape[-1]:
            parts.append(ref.env.reshape(len(q), -1).min(-1))
        np.testing.assert_allclose(low, np.minimum.reduce(parts), atol=1e-12)
        np.testing.assert_array_equal(reason, collision.reference_reason(q, obs)[0])


def test_the_compiled_cost_is_the_hinges_of_the_distances(collision, scene_cfg, rng):
    """:func:`hatraj.robot.fast_cost.cost_and_gradient` at a margin ``m``: per configuration
    the squared hinges ``relu(m - d)^2`` of the obstacle, self and table distances of the
    verdicts' kernel, weighted as the guidance cost (the correction's cost)."""
    from hatraj.robot.fast_cost import cost_and_gradient

    q = _configurations(collision, rng)
    w = (1.0, collision.cfg.self_weight, collision.cfg.floor_weight)
    for obs in (None, sample_human(scene_cfg, rng)["capsules"]):
        for m in (collision.cfg.clearance, 0.05):
            ref = 0.0
            for k, d in enumerate(collision.fast.distances(q, obs, m)):
                ref = ref + w[k] * (np.clip(m - d, 0.0, None) ** 2).reshape(len(q), -1).sum(1)
            c, g = cost_and_gradient(collision, q, obs, margin=m)
            np.testing.assert_allclose(c, ref, rtol=1e-12, atol=1e-15)
            assert g.shape == (len(q), 6) and (c > 0).any()
            assert np.all(g[c == 0] == 0)
