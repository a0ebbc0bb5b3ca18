"""Junctions of commanded motions: continuous in position, velocity and acceleration."""

import numpy as np

from hatraj.core.config import ExecutionConfig, check_params
from hatraj.execution.junction import Commanded, blend, brake, within_limits
from hatraj.execution.time_law import time_law

UP = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])


def _cfg(params) -> ExecutionConfig:
    return check_params(params).execution


def _line(a, b, n=20):
    return a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)


def _continuous(before: Commanded, after: Commanded, i_s: int, cfg) -> None:
    """States equal at the switch; the finite differences across it stay bounded."""
    q0, v0, a0 = before.state(i_s)
    q1, v1, a1 = after.state(i_s)
    np.testing.assert_allclose(q1, q0, atol=1e-12)
    np.testing.assert_allclose(v1, v0, atol=1e-12)
    np.testing.assert_allclose(a1, a0, atol=1e-12)
    assert within_limits(before.state(i_s - 1)[2], after, cfg)
    # the commanded velocity is the derivative of the commanded positions (no hidden jump)
    dt = 1.0 / after.rate_hz
    fd = np.gradient(after.q, dt, axis=0)[1:-1]
    np.testing.assert_allclose(fd, after.qd[1:-1], atol=2.0 * dt * 15.0)


def test_blend_into_a_new_motion_is_c2_at_the_junction(params):
    cfg = _cfg(params)
    old = Commanded.from_motion(time_law(_line(UP, UP + 0.8), cfg), 0)
    i_s = 40  # mid-motion: moving and accelerating
    q_s, v_s, _ = old.state(i_s)
    assert np.abs(v_s).max() > 0.1
    # a new path that leaves along the current direction, then turns (as a warm-started
    # replan does)
    bend = q_s + 0.2
    path = np.concatenate([_line(q_s, bend, 8), _line(bend, bend + [0.3, -0.2, 0.3, 0, 0.1, 0])])
    new = time_law(path, cfg, start_velocity=v_s)
    for w in (0.1, 0.2, 0.4, 0.8):
        cmd = blend(old, new, i_s, w)
        if within_limits(old.state(i_s - 1)[2], cmd, cfg):
            break
    _continuous(old, cmd, i_s, cfg)
    # after the window: exactly the new motion
    k = round(w * old.rate_hz) + 1
    np.testing.assert_allclose(cmd.q[k:], new.positions[k:], atol=1e-12)
    np.testing.assert_allclose(cmd.q[-1], new.positions[-1])


def test_brake_stops_along_the_same_path(params):
    cfg = _cfg(params)
    old = Commanded.from_motion(time_law(_line(UP, UP + 0.8), cfg), 0)
    i_s = 40
    for b in (0.2, 0.4, 0.8):
        cmd = brake(old, i_s, b)
        if within_limits(old.state(i_s - 1)[2], cmd, cfg):
            break
    _continuous(old, cmd, i_s, cfg)
    np.testing.assert_array_equal(cmd.qd[-1], 0.0)
    # on the old straight-line path: every position is UP + s * 0.8, s in [0, 1]
    s = (cmd.q - UP) / 0.8
    np.testing.assert_allclose(s, s[:, :1].repeat(6, 1), atol=1e-9)
    assert np.all(np.diff(s[:, 0]) >= -1e-12)
    assert cmd.q[-1, 0] < old.q[-1, 0]  # stopped before the old motion's end


def test_time_law_starts_at_the_current_speed_along_the_path(params):
    cfg = _cfg(params)
    path = _line(UP, UP + np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0]))
    m = time_law(path, cfg, start_velocity=np.array([0.5, 0, 0, 0, 0, 0]))
    assert 0.0 < m.velocities[0, 0] <= 0.5 + 1e-9
    rest = time_law(path, cfg)
    assert rest.velocities[0, 0] == 0.0 and m.duration < rest.duration


def test_a_stream_sampled_between_its_samples_keeps_its_jerk(params):
    """``Commanded.states`` between samples: positions by the quintic through both samples'
    position, velocity and acceleration (exact on a quintic trajectory; linear positions
    bent the stream at every sample), so a brake re-sampling a motion executes about the
    jerk its commanded accelerations have (the jerk the limits are checked on)."""
    rate = 125.0
    t = np.arange(0.0, 1.0, 1.0 / rate)
    c = np.array([0.3, -0.2, 0.5, 0.1, -0.4, 0.2])  # q = UP + c (t^5 - 2 t^3 + t)
    q = UP + c * (t**5 - 2 * t**3 + t)[:, None]
    qd = c * (5 * t**4 - 6 * t**2 + 1)[:, None]
    qdd = c * (20 * t**3 - 12 * t)[:, None]
    cmd = Commanded(0, rate, q, qd, qdd)
    x = np.array([3.37, 40.5, 77.91])
    tx = x / rate
    exact = UP + c * (tx**5 - 2 * tx**3 + tx)[:, None]
    np.testing.assert_allclose(cmd.states(x)[0], exact, atol=1e-12)
    # brakes re-sample the motion between its samples: the jerk of their positions (what a
    # servo stream executes) stays near the jerk of their commanded accelerations (what
    # within_limits checks): within 0.2x the limit at every switch sample and brake length
    # (78 rad/s^3 at the most here; linear positions: 389)
    cfg = _cfg(params)
    old = Commanded.from_motion(time_law(_line(UP, UP + 2.0), cfg), 0)
    gap = 0.0
    for i_s in range(3, len(old.q) - 5):
        for b in (0.2, 0.4, 0.8):
            cmd = brake(old, i_s, b)
            pos = np.concatenate([old.q[i_s - 3 : i_s], cmd.q])
            acc = np.concatenate([old.qdd[i_s - 1 : i_s], cmd.qdd])
            j_pos = np.abs(np.diff(pos, 3, axis=0)).max() * rate**3
            j_acc = np.abs(np.diff(acc, axis=0)).max() * rate
            gap = max(gap, j_pos - j_acc)
    assert gap <= 0.2 * cfg.jerk_limits[0], gap
