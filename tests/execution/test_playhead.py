"""The playhead: a commanded stream played under the monitor keeps its samples at override 1,
switches to a new motion exactly at its first sample whatever the override did, and holds
the path when the override falls."""

from __future__ import annotations

import numpy as np
import pytest

from hatraj.core.config import ExecutionConfig, MonitorConfig, from_params
from hatraj.execution.junction import Commanded
from hatraj.execution.monitor import SeparationMonitor
from hatraj.execution.playhead import Playhead
from hatraj.robot.kinematics import forward_kinematics

from .test_monitor import Q0, _motion


@pytest.fixture()
def monitor(params, collision):
    ex = from_params(ExecutionConfig, params["execution"], "execution")
    cfg = from_params(MonitorConfig, params["monitor"], "monitor")
    return SeparationMonitor(collision, ex, cfg)


def test_nobody_seen_plays_the_stream_sample_for_sample(monitor):
    m = _motion(Q0, Q0 + [0.8, 0.1, -0.2, 0, 0, 0], 1.5)
    head = Playhead(Commanded.from_motion(m, 0), monitor)
    ticks = [head.tick(None) for _ in range(len(m.positions) + 5)]
    q = np.array([t.q for t in ticks])
    np.testing.assert_allclose(q[: len(m.positions)], m.positions, atol=1e-12)
    np.testing.assert_allclose(q[len(m.positions) :], m.positions[[-1] * 5], atol=1e-12)
    assert head.at_end and not np.any(ticks[-1].qd)


def test_a_new_motion_takes_over_at_its_first_sample_in_the_streams_time(monitor):
    a = Commanded.from_motion(_motion(Q0, Q0 + [0.8, 0, 0, 0, 0, 0], 2.0), 0)
    b = Commanded.from_motion(_motion(Q0, Q0 - [0.5, 0, 0, 0, 0, 0], 1.0), 40)
    head = Playhead(a, monitor)
    head.add(b)
    states = [head.state(float(i)) for i in (39, 40, 41)]
    np.testing.assert_allclose(states[0][0], a.state(39)[0])
    np.testing.assert_allclose(states[1][0], b.state(40)[0])
    np.testing.assert_allclose(states[2][0], b.state(41)[0])
    with pytest.raises(ValueError, match="Hz"):
        head.add(Commanded.at_rest(Q0, 50, 500.0))


def test_a_person_in_the_way_slows_the_playhead_along_the_same_path(monitor, collision):
    m = _motion(Q0, Q0 + [1.2, 0.2, -0.3, 0, 0, 0], 2.0)
    free = Playhead(Commanded.from_motion(m, 0), monitor)
    path = [free.tick(None).q for _ in range(len(m.positions))]
    tool = forward_kinematics(collision.chain, m.positions[3 * len(m.positions) // 4]).ee_pos
    out = np.array([*tool[:2], 0.0]) / np.linalg.norm(tool[:2])
    x = tool + 0.2 * out  # a still torso 5 cm beyond the tool at 3/4 of the path
    near = np.array([[x[0], x[1], 0.0, x[0], x[1], 0.6, 0.15]])
    head = Playhead(Commanded.from_motion(m, 0), monitor)
    ticks = [head.tick(near) for _ in range(3 * len(m.positions))]
    assert min(t.monitor.s for t in ticks) < 1.0  # the person slowed it
    assert head.tau < len(m.positions) * 3
    # every executed position lies on the commanded path (between two of its samples)
    q = np.array([t.q for t in ticks])
    dist = np.min(np.abs(q[:, None] - np.asarray(path)[None]).max(-1), axis=1)
    assert dist.max() < np.abs(np.diff(m.positions, axis=0)).max() + 1e-9
