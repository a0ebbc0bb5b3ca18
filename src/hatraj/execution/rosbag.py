"""Planned motions as a ROS 2 bag (rosbag2, MCAP storage), written without a ROS install.

Per plan, in order, on a clock that starts at ``start_ns`` (ns since the epoch):

- ``trajectory_topic``: one ``trajectory_msgs/msg/JointTrajectory`` (the UR5's ROS joint
  names, every point of the timed motion with positions, velocities, accelerations and
  ``time_from_start``), stamped when its motion starts;
- ``joint_states_topic``: one ``sensor_msgs/msg/JointState`` per controller period of the
  motion (position and velocity), stamped at its instant;
- ``scene_topic``: one ``std_msgs/msg/String`` with the plan's scene id, stamped with the
  trajectory.

The next plan starts ``gap_s`` after the previous one ends. The bag folder is written next
to ``out`` and renamed into place when complete.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from hatraj.execution.export import UR5_JOINTS

__all__ = ["DEFAULT_TOPICS", "read_rosbag2", "write_rosbag2"]

# the UR ROS 2 driver's trajectory controller topic, the joint states, the scene id
DEFAULT_TOPICS = {
    "trajectory": "/scaled_joint_trajectory_controller/joint_trajectory",
    "joint_states": "/joint_states",
    "scene": "/hatraj/scene_id",
}
_TYPES = {
    "trajectory": "trajectory_msgs/msg/JointTrajectory",
    "joint_states": "sensor_msgs/msg/JointState",
    "scene": "std_msgs/msg/String",
}


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _stamp(ts, ns: int):
    return ts.types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)


def _duration(ts, t: float):
    ns = round(t * 1e9)
    return ts.types["builtin_interfaces/msg/Duration"](sec=ns // 10**9, nanosec=ns % 10**9)


def write_rosbag2(
    plans: Sequence[tuple[str, dict[str, np.ndarray]]],
    out: str | Path,
    start_ns: int,
    topics: dict[str, str] | None = None,
    gap_s: float = 1.0,
) -> Path:
    """Write ``plans`` (``(scene_id, motion)``, each motion as :func:`motion_from_json`
    returns it: ``time_from_start [N]`` s, ``positions / velocities / accelerations
    [N, 6]`` rad, rad/s, rad/s^2) as a rosbag2 folder ``out`` (MCAP). An existing ``out``
    is replaced only when it is a rosbag2 folder (it holds ``metadata.yaml``)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    out = Path(out)
    if out.exists() and not (out.is_dir() and (out / "metadata.yaml").is_file()):
        raise FileExistsError(
            f"{out}: exists and is not a rosbag2 folder: remove it or choose another --out"
        )
    topics = {**DEFAULT_TOPICS, **(topics or {})}
    ts = _typestore()
    T = ts.types
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        with Writer(tmp, version=8, storage_plugin=StoragePlugin.MCAP) as w:
            conns = {k: w.add_connection(topics[k], _TYPES[k], typestore=ts) for k in _TYPES}
            t0 = int(start_ns)
            for scene_id, m in plans:
                t, q = m["time_from_start"], m["positions"]
                qd, qdd = m["velocities"], m["accelerations"]
                points = [
                    T["trajectory_msgs/msg/JointTrajectoryPoint"](
                        positions=q[i].astype(np.float64),
                        velocities=qd[i].astype(np.float64),
                        accelerations=qdd[i].astype(np.float64),
                        effort=np.zeros(0, np.float64),
                        time_from_start=_duration(ts, float(t[i])),
                    )
                    for i in range(len(t))
                ]
                header = T["std_msgs/msg/Header"](stamp=_stamp(ts, t0), frame_id="")
                traj = T[_TYPES["trajectory"]](
                    header=header, joint_names=list(UR5_JOINTS), points=points
                )
                w.write(conns["trajectory"], t0, ts.serialize_cdr(traj, _TYPES["trajectory"]))
                sid = T[_TYPES["scene"]](data=str(scene_id))
                w.write(conns["scene"], t0, ts.serialize_cdr(sid, _TYPES["scene"]))
                for i in range(len(t)):
                    ns = t0 + round(float(t[i]) * 1e9)
                    js = T[_TYPES["joint_states"]](
                        header=T["std_msgs/msg/Header"](stamp=_stamp(ts, ns), frame_id=""),
                        name=list(UR5_JOINTS),
                        position=q[i].astype(np.float64),
                        velocity=qd[i].astype(np.float64),
                        effort=np.zeros(0, np.float64),
                    )
                    w.write(
                        conns["joint_states"], ns, ts.serialize_cdr(js, _TYPES["joint_states"])
                    )
                t0 += round((float(t[-1]) + gap_s) * 1e9)
        if out.exists():
            old = out.with_name(f".{out.name}.old-{os.getpid()}")
            out.rename(old)
            tmp.rename(out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            tmp.rename(out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def read_rosbag2(path: str | Path) -> dict[str, list[tuple[int, object]]]:
    """Every message of a rosbag2 folder, deserialized: ``{topic: [(timestamp_ns, msg)]}``
    in bag order (what a ROS 2 subscriber or ``ros2 bag play`` would deliver)."""
    from rosbags.rosbag2 import Reader

    ts = _typestore()
    out: dict[str, list[tuple[int, object]]] = {}
    with Reader(Path(path)) as r:
        for conn, stamp, raw in r.messages():
            out.setdefault(conn.topic, []).append((stamp, ts.deserialize_cdr(raw, conn.msgtype)))
    return out
