"""The time law: limits on the sampled motion, at rest at both ends, the checked path."""

import dataclasses

import numpy as np
import pytest

from hatraj.core.config import ExecutionConfig, from_params
from hatraj.execution import separation_profile, time_law
from hatraj.execution.separation import allowed_speed
from hatraj.execution.time_law import path_deviation

UP = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])


@pytest.fixture(scope="module")
def ex(params) -> ExecutionConfig:
    return from_params(ExecutionConfig, params["execution"], "execution")


def _path(T=64, scale=1.0):
    s = np.linspace(0.0, 1.0, T)[:, None]
    delta = scale * np.array([1.2, 0.5, -0.8, 0.3, 0.6, -1.0])
    bump = 0.2 * np.sin(np.pi * s) * np.array([0.3, -0.2, 0.1, 0.0, 0.2, 0.0])
    return UP + (3 * s**2 - 2 * s**3) * delta + bump


@pytest.mark.parametrize("rate", [125.0, 500.0])
def test_limits_hold_on_the_samples_and_their_finite_differences(ex, rate):
    path = _path()
    m = time_law(path, ex, rate_hz=rate)
    vlim, alim = np.asarray(ex.velocity_limits), np.asarray(ex.acceleration_limits)
    jlim = np.asarray(ex.jerk_limits)
    period = 1.0 / rate
    np.testing.assert_allclose(np.diff(m.time_from_start), period, rtol=0, atol=1e-12)
    assert np.all(np.abs(m.velocities) <= vlim + 1e-9)
    assert np.all(np.abs(m.accelerations) <= alim + 1e-9)
    assert np.all(np.abs(m.jerks) <= jlim + 1e-6)
    # the positions' own finite differences agree with the stated velocities and limits
    fd_v = np.diff(m.positions, axis=0) / period
    assert np.all(np.abs(fd_v) <= vlim * 1.01)
    fd_a = np.diff(m.positions, 2, axis=0) / period**2
    assert np.all(np.abs(fd_a) <= alim * 1.05 + 1e-6)
    assert all(v <= 1.0 + 1e-9 for v in m.peak_ratios().values())
    # at rest at both ends, the start exact, the end the path's end
    assert np.all(m.velocities[[0, -1]] == 0) and np.all(m.accelerations[[0, -1]] == 0)
    np.testing.assert_array_equal(m.positions[0], path[0])
    np.testing.assert_array_equal(m.positions[-1], path[-1])
    assert path_deviation(m, path) < 2e-3  # every sample on the checked polyline


def test_a_longer_path_takes_longer_and_a_still_one_is_a_single_sample(ex):
    short, long_ = time_law(_path(scale=0.3), ex), time_law(_path(scale=1.0), ex)
    assert long_.duration > short.duration > 0
    still = time_law(np.repeat(UP[None], 8, axis=0), ex)
    assert still.duration == 0.0 and len(still.positions) == 1
    with pytest.raises(ValueError, match="path"):
        time_law(UP[None], ex)


def test_lower_acceleration_limits_give_a_longer_motion(ex):
    slow = dataclasses.replace(ex, acceleration_limits=(1.4,) * 6, jerk_limits=(1e6,) * 6)
    fast = dataclasses.replace(ex, jerk_limits=(1e6,) * 6)
    ms, mf = time_law(_path(), slow), time_law(_path(), fast)
    assert ms.duration > 1.5 * mf.duration
    assert np.abs(ms.accelerations).max() <= 1.4 + 1e-9


def test_separation_bound_slows_the_path_near_a_capsule_only(collision, ex):
    """A capsule beside the middle of the path: the timed motion moves slower there than
    without the bound, and as fast elsewhere (the bound is local)."""
    path = _path()
    from hatraj.robot.kinematics import forward_kinematics

    mid = forward_kinematics(collision.chain, path[32]).ee_pos
    far = np.array([[5.0, 5.0, 0.0, 5.0, 5.0, 1.0, 0.1]])
    cfg = dataclasses.replace(ex, human_speed=0.0, reaction_time=0.1, stopping_time=0.1)
    near = np.array([[*(mid + [0.0, 0.13, -0.2]), *(mid + [0.0, 0.13, 0.2]), 0.05]])
    sep_near = separation_profile(collision, path, near)
    sep_far = separation_profile(collision, path, far)
    assert sep_near.distance[32] < sep_near.distance[0]
    m_free = time_law(path, cfg)
    m_near = time_law(path, cfg, separation=sep_near)
    m_far = time_law(path, cfg, separation=sep_far)
    assert m_far.duration == pytest.approx(m_free.duration, rel=1e-6)  # nothing close
    assert m_near.duration > m_free.duration * 1.05  # slowed
    # where the path is near the capsule, the EE moves no faster than the bound allows
    # (+ the collaborative floor); far from it, no slower than without the bound
    ee = forward_kinematics(collision.chain, m_near.positions).ee_pos
    speed = np.linalg.norm(np.gradient(ee, axis=0), axis=1) * m_near.rate_hz
    d = (
        collision.distances(m_near.positions, near, threshold=10.0)
        .env.reshape(len(ee), -1)
        .min(-1)
    )
    close = d < np.percentile(d, 20)
    assert np.all(speed[close] <= allowed_speed(d[close], cfg) * 1.05 + 1e-3)


def test_allowed_speed_follows_the_protective_separation_distance(ex):
    cfg = dataclasses.replace(ex, collaborative_speed=0.0)
    reach = cfg.human_speed * (cfg.reaction_time + cfg.stopping_time)
    d0 = reach + cfg.intrusion + cfg.uncertainty
    assert allowed_speed(np.array([d0 - 0.01]), cfg)[0] == 0.0
    v = allowed_speed(np.array([d0 + 0.1]), cfg)[0]
    assert v == pytest.approx(0.1 / (cfg.reaction_time + 0.5 * cfg.stopping_time))
    assert allowed_speed(np.array([0.0]), ex)[0] == ex.collaborative_speed


def test_vectorized_evaluation_equals_toppras_constant_acceleration_trajectory():
    """The time law evaluates TOPP-RA's parameterization itself (vectorized): the same
    positions, velocities and accelerations as toppra's ``ParametrizeConstAccel``."""
    import toppra as ta
    from toppra.parametrizer import ParametrizeConstAccel

    from hatraj.execution.time_law import _ConstAccel

    path = _path()
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    spline = ta.SplineInterpolator(s, path)
    grid = np.linspace(0.0, s[-1], 50)
    sd = 0.5 + np.sin(np.linspace(0.0, np.pi, 50))  # any non-negative path velocity
    sd[0] = sd[-1] = 0.0
    ours, ref = _ConstAccel(spline, grid, sd), ParametrizeConstAccel(spline, grid, sd)
    assert ours.duration == pytest.approx(ref.duration, rel=1e-12)
    t = np.linspace(0.0, ref.duration, 333)
    for order in (0, 1, 2):
        np.testing.assert_allclose(ours(t, order), ref(t, order), atol=1e-9)


def test_the_jerk_filter_keeps_every_limit_without_the_2x_stretch(ex):
    """TOPP-RA's acceleration steps, averaged over ``2 a / j``: the same limits on the
    samples, at rest at both ends, on the same path, and much faster than stretching the
    steps (which slowed every motion about 2x)."""
    path = _path()
    fast = dataclasses.replace(ex, jerk_filter=True, acceleration_scaling=1.0)
    slow = dataclasses.replace(fast, jerk_filter=False)
    mf, ms = time_law(path, fast), time_law(path, slow)
    assert mf.duration < 0.75 * ms.duration
    assert mf.stretch < 1.2 < ms.stretch
    for m in (mf, ms):
        assert all(v <= 1.0 + 1e-9 for v in m.peak_ratios().values())
        assert np.all(m.velocities[[0, -1]] == 0) and np.all(m.accelerations[[0, -1]] == 0)
        np.testing.assert_array_equal(m.positions[[0, -1]], path[[0, -1]])
        assert path_deviation(m, path) < 2e-3
    # continuous acceleration: no sample-to-sample step beyond the jerk limit's
    step = np.abs(np.diff(mf.accelerations, axis=0)).max(0)
    assert np.all(step <= np.asarray(ex.jerk_limits) / mf.rate_hz + 1e-9)


def test_acceleration_scaling_leaves_the_online_layer_its_headroom(ex):
    half = dataclasses.replace(ex, acceleration_scaling=0.5)
    full = dataclasses.replace(ex, acceleration_scaling=1.0)
    mh, mf = time_law(_path(), half), time_law(_path(), full)
    alim, jlim = np.asarray(ex.acceleration_limits), np.asarray(ex.jerk_limits)
    assert np.all(np.abs(mh.accelerations) <= 0.5 * alim + 1e-9)
    assert np.all(np.abs(mh.jerks) <= 0.5 * jlim + 1e-6)
    assert np.abs(mf.accelerations).max() > 0.6 * alim.max()  # beyond the half: the full limits
    assert mf.duration < mh.duration
    with pytest.raises(ValueError, match="acceleration_scaling"):
        dataclasses.replace(ex, acceleration_scaling=0.0).check("execution")


def test_timing_many_motions_keeps_one_toppra_log_handler_and_the_same_motion(ex):
    """TOPP-RA's logging is set up once a process (its setup adds a console handler per
    call: a warning was printed once per motion timed before it), and the limits' constraint
    objects are made once: the hundredth motion is the first one's, bit for bit."""
    import logging

    path = np.linspace(np.zeros(6), np.array([1.0, -0.5, 0.8, 0.2, -0.3, 0.6]), 12)
    first = time_law(path, ex)
    handlers = len(logging.getLogger("toppra").handlers)
    for _ in range(100):
        last = time_law(path, ex)
    assert len(logging.getLogger("toppra").handlers) == handlers
    np.testing.assert_array_equal(last.positions, first.positions)
    np.testing.assert_array_equal(last.time_from_start, first.time_from_start)
    slower = time_law(path, dataclasses.replace(ex, acceleration_limits=[5.0] * 6))
    assert slower.duration > first.duration  # a cached constraint per limits, not one for all


def test_a_rejected_motion_names_the_joint_limits_its_spline_overshoots(collision, ex):
    """A path whose middle waypoint sits on a joint limit (the base at its URDF limit
    between it - 0.5 and it - 0.1): the spline through it overshoots the limit, on the
    densified path too, and the rejection says so (it said clearance)."""
    from hatraj.execution.time_law import timed_motion

    top = collision.upper[0]
    path = np.stack([UP.copy() for _ in range(3)])
    path[:, 0] = [top - 0.5, top, top - 0.1]
    path[:, 5] = [0.0, 0.3, 0.6]
    cfg = dataclasses.replace(ex, separation=False)
    motion, why = timed_motion(collision, path, None, cfg)
    assert motion is None and why == "the timed motion leaves the joint limits"
    inside = path.copy()
    inside[1, 0] = top - 0.2
    motion, why = timed_motion(collision, inside, None, cfg)
    assert motion is not None and why == ""
