"""Online speed and separation monitoring: a person still at 1 m leaves full speed, a person
walking at the robot stops it before the protective distance is crossed, a hand held still
beyond the goal lets it arrive slowing; scaling keeps the path and the limits."""

from __future__ import annotations

import numpy as np
import pytest

from hatraj.core.config import ExecutionConfig, MonitorConfig, from_params
from hatraj.execution.monitor import SeparationMonitor, play_monitored
from hatraj.execution.time_law import Motion
from hatraj.robot.kinematics import forward_kinematics

Q0 = np.array([0.0, -1.57, 1.2, -1.2, -1.57, 0.0])
_START_ACCEL = 4.0  # m/s^2: a walker's start from rest


def _motion(q0, q1, duration: float, rate: float = 125.0) -> Motion:
    """A minimum-jerk joint motion q0 -> q1 (rest to rest) sampled at ``rate``."""
    t = np.arange(0.0, duration + 1e-9, 1.0 / rate)
    x = t / duration
    p = 10 * x**3 - 15 * x**4 + 6 * x**5
    v = (30 * x**2 - 60 * x**3 + 30 * x**4) / duration
    a = (60 * x - 180 * x**2 + 120 * x**3) / duration**2
    dq = np.asarray(q1) - np.asarray(q0)
    return Motion(t, q0 + p[:, None] * dq, v[:, None] * dq, a[:, None] * dq, {}, rate, 1.0, False)


@pytest.fixture()
def setup(params, collision):
    ex = from_params(ExecutionConfig, params["execution"], "execution")
    cfg = from_params(MonitorConfig, params["monitor"], "monitor")
    return ex, cfg, SeparationMonitor(collision, ex, cfg)


def _torso(x: float, y: float = 0.0) -> np.ndarray:
    return np.array([[x, y, 0.0, x, y, 0.6, 0.15]])


def _within_limits(out, ex, rate):
    q = out["positions"]
    v = np.diff(q, axis=0) * rate
    a = np.diff(v, axis=0) * rate
    j = np.diff(a, axis=0) * rate
    assert np.all(np.abs(v) <= np.asarray(ex.velocity_limits) * 1.001)
    assert np.all(np.abs(a) <= np.asarray(ex.acceleration_limits) * 1.001)
    assert np.all(np.abs(j) <= np.asarray(ex.jerk_limits) * 1.001)


def test_a_person_still_at_1_m_leaves_full_speed(setup):
    _, _, mon = setup
    m = _motion(Q0, Q0 + [1.2, 0.2, -0.3, 0, 0, 0], 2.0)
    out, ticks = play_monitored(m, lambda t: _torso(-1.0, 0.6), mon, 10.0)
    assert all(t.s == 1.0 for t in ticks)
    np.testing.assert_allclose(out["positions"], m.positions, atol=1e-12)
    np.testing.assert_allclose(out["velocities"], m.velocities, atol=1e-12)
    assert min(t.separation - t.protective for t in ticks) > 0


def test_a_person_walking_at_the_robot_stops_it_first(setup, params):
    ex, _, mon = setup
    m = _motion(Q0, Q0 + [1.5, 0.3, -0.4, 0.2, 0, 0], 3.0)

    def walker(t):  # from 2.5 m at 1.6 m/s straight at the base, then standing at 0.45 m
        return _torso(max(2.5 - 1.6 * t, 0.45))

    out, ticks = play_monitored(m, walker, mon, 8.0)
    speed = np.linalg.norm(out["velocities"], axis=1)
    stops = [i for i, t in enumerate(ticks) if t.stop]
    assert stops, "the walker comes within the protective distance: a protective stop"
    first = stops[0]
    # until the stop: the separation at least the protective distance at the executed speed
    assert all(t.separation >= t.protective - 1e-9 for t in ticks[:first])
    # the stop: at rest within the stopping time T_s, before the person arrives
    rest = next(i for i in range(first, len(ticks)) if speed[i] < 1e-6)
    assert (rest - first) / m.rate_hz <= ex.stopping_time
    assert ticks[rest].separation >= ex.intrusion + ex.uncertainty
    assert out["tau"][-1] < m.duration  # held while the person stands there
    _within_limits(out, ex, m.rate_hz)
    # the path is kept: every executed position lies on the planned one
    dense = np.linspace(0, m.duration, 20001)
    from hatraj.execution.monitor import _hermite

    path = np.array([_hermite(m, x)[0] for x in dense])
    gap = np.min(np.linalg.norm(out["positions"][:, None] - path[None, ::20], axis=-1), axis=1)
    assert gap.max() < 2e-3


def test_a_hand_held_still_beyond_the_goal_lets_it_arrive_slowing(setup, collision):
    ex, _, mon = setup
    q1 = Q0 + np.array([0.6, 0.35, -0.5, 0.1, 0.0, 0.0])
    m = _motion(Q0, q1, 1.0)  # (slower, the separation on the meshes never binds)
    fk = forward_kinematics(collision.chain, q1)
    u = fk.ee_rot[:, 2]  # the hand 10 cm beyond the goal along the tool, the forearm behind
    hand = np.array([[*(fk.ee_pos + 0.1 * u), *(fk.ee_pos + 0.35 * u), 0.045]])
    out, ticks = play_monitored(m, lambda t: hand, mon, 20.0)
    assert out["tau"][-1] == pytest.approx(m.duration)  # arrived
    assert min(t.s for t in ticks) < 0.999  # slowed near the hand
    assert all(t.separation >= t.protective - 1e-9 for t in ticks)
    assert out["time_from_start"][-1] > m.duration
    _within_limits(out, ex, m.rate_hz)


def test_the_stopping_time_is_the_override_s_own_fall(setup, collision):
    """``monitor.stopping: limits``: ``T_s`` is the time the override needs to fall to 0
    within the joint limits (short while slow, never above the fall from full speed), so
    the robot nears a still hand sooner than with the fixed ``execution.stopping_time``,
    the protective distance held at every tick either way."""
    import dataclasses

    ex, cfg, _ = setup
    q1 = Q0 + np.array([0.6, 0.35, -0.5, 0.1, 0.0, 0.0])
    m = _motion(Q0, q1, 1.0)
    fk = forward_kinematics(collision.chain, q1)
    u = fk.ee_rot[:, 2]
    hand = np.array([[*(fk.ee_pos + 0.1 * u), *(fk.ee_pos + 0.35 * u), 0.045]])
    ends = {}
    for stopping in ("fixed", "limits"):
        mon = SeparationMonitor(collision, ex, dataclasses.replace(cfg, stopping=stopping))
        out, ticks = play_monitored(m, lambda t: hand, mon, 20.0)
        assert out["tau"][-1] == pytest.approx(m.duration)
        assert all(t.separation >= t.protective - 1e-9 for t in ticks)
        _within_limits(out, ex, m.rate_hz)
        ends[stopping] = out["time_from_start"][-1]
        ts = np.array([t.stopping_time for t in ticks])
        if stopping == "fixed":
            assert np.all(ts == ex.stopping_time)
        else:
            # the override's fall from the executed state: short where the robot crawls
            speed = np.abs(out["velocities"]).max(1)
            crawl = (speed > 1e-6) & (speed < 0.1 * speed.max())
            assert crawl.any() and ts[crawl].max() < 0.5 * ex.stopping_time
    assert ends["limits"] < ends["fixed"] - 0.05  # 1.02 vs 1.14 s for a 1 s motion


def test_untracked_assumes_the_worst_case_speed(setup, params, collision):
    ex, _, _ = setup
    worst = SeparationMonitor(
        collision, ex, from_params(MonitorConfig, {**params["monitor"], "tracked": False}, "m")
    )
    m = _motion(Q0, Q0 + [1.2, 0.2, -0.3, 0, 0, 0], 2.0)
    _, ticks = play_monitored(m, lambda t: _torso(-0.8, 0.5), worst, 30.0)
    assert min(t.s for t in ticks) < 1.0 and all(t.v_human == ex.human_speed for t in ticks)
    # the same person, still and tracked: full speed
    _, tracked = play_monitored(m, lambda t: _torso(-0.8, 0.5), setup[2], 30.0)
    assert all(t.s == 1.0 for t in tracked)


def test_the_binding_separation_is_the_meshes_not_the_capsules(setup, collision):
    """The capsules bound the separation from below; where a pair binds the monitor measures
    it on the link's mesh: never closer than the capsules say, never slower, and the
    protective distance held at every tick."""
    ex, _, mon = setup
    caps_only = SeparationMonitor(collision, ex, mon.cfg, exact=False)
    q1 = Q0 + np.array([0.6, 0.35, -0.5, 0.1, 0.0, 0.0])
    m = _motion(Q0, q1, 1.0)
    fk = forward_kinematics(collision.chain, q1)
    u = fk.ee_rot[:, 2]
    hand = np.array([[*(fk.ee_pos + 0.08 * u), *(fk.ee_pos + 0.33 * u), 0.045]])
    out, ticks = play_monitored(m, lambda t: hand, mon, 20.0)
    out_c, ticks_c = play_monitored(m, lambda t: hand, caps_only, 20.0)
    assert all(t.separation >= t.protective - 1e-9 for t in ticks)
    # both arrive; on the meshes (farther than the capsules) sooner, never slowed as much
    assert out["tau"][-1] == pytest.approx(m.duration) == out_c["tau"][-1]
    assert out["time_from_start"][-1] < out_c["time_from_start"][-1]
    assert min(t.s for t in ticks) > min(t.s for t in ticks_c)
    assert min(t.separation for t in ticks) >= min(t.separation for t in ticks_c)


@pytest.mark.parametrize("stopping", ["fixed", "limits"])
def test_people_walking_at_a_timed_motion_keep_the_protective_distance_and_the_limits(
    setup, collision, stopping
):
    """A torso and a forearm walking from 1.2-2.5 m at 0.5-1.6 m/s toward the base from
    every side, starting at random instants (from rest: the protective distance cannot hold
    at the tick a person jumps to full speed), against straight paths timed by the time law:
    until a protective stop the separation is at least the protective distance at every
    tick (the braking envelope: the override falls before the allowed one does), and the
    executed samples keep the limits by finite differences (the override landing softly
    at 1 and at its target). With ``monitor.stopping: limits`` (``T_s`` the override's own
    fall, shorter than ``execution.stopping_time``) the same walkers are met slower, not
    stopped."""
    import dataclasses

    from hatraj.execution.time_law import time_law

    ex, cfg, _ = setup
    ex = dataclasses.replace(ex, separation=False)
    cfg = dataclasses.replace(cfg, stopping=stopping)
    rng = np.random.default_rng(0)
    stopped = 0
    for _ in range(12):
        q1 = Q0 + rng.uniform(-1, 1, 6) * [1.5, 0.5, 0.6, 0.8, 0.8, 1.0]
        m = time_law(Q0 + np.linspace(0, 1, 32)[:, None] * (q1 - Q0), ex)
        az = rng.uniform(-np.pi, np.pi)
        r0, speed, stop = rng.uniform(1.2, 2.5), rng.uniform(0.5, 1.6), rng.uniform(0.35, 0.7)
        t0, u = rng.uniform(0, 0.8), np.array([np.cos(az), np.sin(az)])

        def walker(t, u=u, r0=r0, speed=speed, stop=stop, t0=t0):
            w = max(t - t0, 0.0)  # from rest at 4 m/s^2 (a brisk start) to the walking speed
            ramp = speed / _START_ACCEL
            walked = 0.5 * _START_ACCEL * min(w, ramp) ** 2 + speed * max(w - ramp, 0.0)
            r = max(r0 - walked, stop)
            (x, y), (fx, fy) = r * u, (r - 0.3) * u
            return np.array([[x, y, -0.2, x, y, 0.5, 0.15], [x, y, 0.4, fx, fy, 0.35, 0.05]])

        out, ticks = play_monitored(m, walker, SeparationMonitor(collision, ex, cfg), 3.0)
        first = next((i for i, t in enumerate(ticks) if t.stop), len(ticks))
        stopped += first < len(ticks) or min(t.s for t in ticks) < 0.9
        # (within 1 mm: the envelope assumes the tracked speeds hold; the walker accelerates)
        assert all(t.separation >= t.protective - 1e-3 for t in ticks[:first])
        _within_limits(out, ex, m.rate_hz)
    assert stopped >= 3  # the draw holds protective stops or an override slowed by them


def test_a_robot_inside_the_margin_of_a_still_hand_does_not_creep_along_it(
    setup, params, collision
):
    """A start 12 mm from a still hand on the meshes (inside ``C + Z``, 20 mm): a motion
    along it (the tool spinning in place) does not start (``monitor.retreat`` frees only
    points whose separation grows; it used to let them creep along inside the protective
    distance), and read strictly nothing moves at all."""
    ex, _, mon = setup
    q1 = Q0 + np.array([0.6, 0.35, -0.5, 0.1, 0.0, 0.0])
    fk = forward_kinematics(collision.chain, q1)
    u = fk.ee_rot[:, 2]
    hand = np.array([[*(fk.ee_pos + 0.1 * u), *(fk.ee_pos + 0.35 * u), 0.045]])
    pairs = np.array([[c, 0] for c in range(len(collision.caps.radius))])

    def meshes() -> float:  # the start's separation from the hand on the robot's meshes
        return float(np.min(collision.exact.capsule_obstacle_distances(q1, hand, pairs)))

    for _ in range(8):  # the hand moved along the tool until the start is 12 mm off it
        hand[0, :6] += np.tile((0.012 - meshes()) * u, 2)
    assert abs(meshes() - 0.012) < 2e-4
    along = _motion(q1, q1 + np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), 1.0)
    out, ticks = play_monitored(along, lambda t: hand, mon, 2.0)
    assert out["tau"][-1] < 1e-6 and ticks[-1].stop
    assert np.abs(out["velocities"]).max() < 1e-6
    strict = SeparationMonitor(
        collision, ex, from_params(MonitorConfig, {**params["monitor"], "retreat": False}, "m")
    )
    out_s, _ = play_monitored(along, lambda t: hand, strict, 2.0)
    assert out_s["tau"][-1] < 1e-6


def test_a_person_speeding_up_lowers_the_allowed_override_never_raises_it(setup):
    """The braking envelope with the tracked approach acceleration: a person speeding up
    toward the robot allows at most what the same person at a constant speed does, less
    where the budget would run out within the override's fall; none: the same."""
    from hatraj.execution.monitor import OverrideFall, _pair_overrides

    ex, _, _ = setup
    rng = np.random.default_rng(3)
    d = rng.uniform(0.2, 1.2, 500)
    v_h, v_r = rng.uniform(0.0, 1.6, 500), rng.uniform(0.0, 1.5, 500)
    away = np.zeros(500, bool)
    fall = OverrideFall(s=1.0, r=5.0, a=40.0)
    still = _pair_overrides(d, v_h, v_r, away, ex, fall)
    same = _pair_overrides(d, v_h, v_r, away, ex, fall, np.zeros(500))
    faster = _pair_overrides(d, v_h, v_r, away, ex, fall, np.full(500, 6.0))
    np.testing.assert_array_equal(same, still)
    assert np.all(faster <= still + 1e-12)
    assert np.mean(faster < still - 1e-6) > 0.2
