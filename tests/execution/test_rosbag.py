"""The rosbag2 export read back with the same field library, compared with the JSON."""

from __future__ import annotations

import numpy as np
import pytest

from hatraj.execution.export import UR5_JOINTS, joint_trajectory
from hatraj.execution.rosbag import DEFAULT_TOPICS, read_rosbag2, write_rosbag2


def _motion(n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.008
    return {
        "time_from_start": t,
        "positions": rng.normal(size=(n, 6)),
        "velocities": rng.normal(size=(n, 6)),
        "accelerations": rng.normal(size=(n, 6)),
    }


def test_bag_holds_each_plan_as_its_json(tmp_path):
    plans = [("a", _motion(40, 0)), ("b", _motion(25, 1))]
    out = write_rosbag2(plans, tmp_path / "bag", start_ns=10**18, gap_s=0.5)
    msgs = read_rosbag2(out)
    trajs = msgs[DEFAULT_TOPICS["trajectory"]]
    assert [m.data for _, m in msgs[DEFAULT_TOPICS["scene"]]] == ["a", "b"]
    assert len(trajs) == 2 and len(msgs[DEFAULT_TOPICS["joint_states"]]) == 65
    for (stamp, msg), (_, m) in zip(trajs, plans):
        ref = joint_trajectory(m)
        assert list(msg.joint_names) == ref["joint_names"] == list(UR5_JOINTS)
        assert len(msg.points) == len(ref["points"])
        for p, r in zip(msg.points, ref["points"]):
            for k in ("positions", "velocities", "accelerations"):
                np.testing.assert_array_equal(getattr(p, k), r[k])
            assert (p.time_from_start.sec, p.time_from_start.nanosec) == (
                r["time_from_start"]["sec"],
                r["time_from_start"]["nanosec"],
            )
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamp
    # the second plan starts gap_s after the first ends; joint states at the motion's times
    assert trajs[1][0] - trajs[0][0] == round((0.008 * 39 + 0.5) * 1e9)
    js = msgs[DEFAULT_TOPICS["joint_states"]]
    np.testing.assert_array_equal(js[3][1].position, plans[0][1]["positions"][3])
    assert js[3][0] - trajs[0][0] == round(0.024 * 1e9)


def test_an_existing_bag_is_replaced_and_anything_else_refused(tmp_path):
    bag = write_rosbag2([("a", _motion(5, 0))], tmp_path / "bag", start_ns=0)
    write_rosbag2([("b", _motion(5, 1))], bag, start_ns=0)
    assert [m.data for _, m in read_rosbag2(bag)[DEFAULT_TOPICS["scene"]]] == ["b"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag"]  # no temp folder left
    (tmp_path / "file").write_text("x")
    with pytest.raises(FileExistsError, match="not a rosbag2 folder"):
        write_rosbag2([("a", _motion(5, 0))], tmp_path / "file", start_ns=0)
