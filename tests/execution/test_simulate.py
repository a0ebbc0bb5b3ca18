"""Simulated execution in MuJoCo: tracking, and contacts with the human and the table."""

import numpy as np

from hatraj.execution import time_law
from hatraj.execution.simulate import simulate_motion
from hatraj.robot.kinematics import forward_kinematics
from tests.execution.test_time_law import _path


def test_mujoco_tracks_a_free_motion_and_reports_a_contact_on_the_path(collision, params):
    from hatraj.core.config import check_params

    ex = check_params(params).execution
    path = _path()
    m = time_law(path, ex)
    far = np.array([[5.0, 5.0, 0.0, 5.0, 5.0, 1.0, 0.1]])
    free = simulate_motion(collision.robot, m, far, ex.sim_kp, ex.sim_kv, ex.sim_timestep)
    assert free.contacts == 0 and free.contact_pairs == []
    assert free.max_error_rad < 0.05 and free.rms_error_rad < free.max_error_rad
    assert free.steps == len(m.positions) * round(1.0 / (m.rate_hz * ex.sim_timestep))
    mid = forward_kinematics(collision.chain, path[32]).ee_pos  # a ball on the path's middle
    ball = np.array([[*mid, *(mid + 0.01), 0.05]])
    hit = simulate_motion(collision.robot, m, ball, ex.sim_kp, ex.sim_kv, ex.sim_timestep)
    assert hit.contacts > 0 and any("obstacle 0" in p for p in hit.contact_pairs)
