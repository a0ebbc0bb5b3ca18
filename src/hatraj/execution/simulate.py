"""Simulated execution: the UR5 in MuJoCo tracks a timed motion, an independent check.

The model is built from the same URDF and collision meshes (``example-robot-data``; visual
meshes dropped), with the F/T sensor + plate as a cylinder on ``tool0``, gravity compensated
on every link (as a UR controller does), and per joint a PD servo with velocity feed-forward,
``kp (q_ref - q) + kv (v_ref - dq)`` (a position actuator of stiffness ``kp`` N m/rad and a
velocity actuator of gain ``kv`` N m s/rad). The human's capsules and the table (the plane
z = 0) are added as contact-only geometry: the robot's geoms collide with them, not with
each other, and the base and shoulder, which stand on the table, are exempt from it.
MuJoCo collides the convex hull of each link mesh, which is fatter than the mesh where a
link is concave, so a contact here is conservative; ``min_contact_dist`` (the deepest
penetration, m) tells a hull's graze from a collision. The motion's positions are the
actuators' set points, held for each controller period while the
physics steps at ``timestep``.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np

from hatraj.execution.time_law import Motion
from hatraj.robot.ur5 import UR5

__all__ = ["SimResult", "simulate_motion"]

_ROBOT, _WORLD = 1, 2  # contact bit masks: robot geoms touch only world geoms
_ON_TABLE = ("base_link", "shoulder_link")


@dataclasses.dataclass
class SimResult:
    """Tracking of one motion: ``max_error_rad`` (max over joints and time of |q - q_ref|),
    ``rms_error_rad``, ``contacts`` (physics steps with a robot-human or robot-table contact),
    ``contact_pairs`` (names of the geoms that touched)."""

    max_error_rad: float
    rms_error_rad: float
    contacts: int
    contact_pairs: list[str]
    steps: int
    min_contact_dist: float = 0.0  # m, the deepest contact (negative: penetration)


def _urdf_for_mujoco(robot: UR5) -> str:
    xml = robot.urdf_path.read_text()
    share = robot.urdf_path.parents[3]
    xml = re.sub(r"<visual>.*?</visual>", "", xml, flags=re.S)
    xml = xml.replace("package://example-robot-data/robots/", str(share / "robots") + "/")
    xml = xml.replace("package://", str(share) + "/")
    ext = '<mujoco><compiler fusestatic="false" discardvisual="true" strippath="false"/></mujoco>'
    return re.sub(r"(<robot[^>]*>)", r"\1" + ext, xml, count=1)


def _build(robot: UR5, capsules: np.ndarray, kp: float, kv: float, timestep: float):
    import mujoco

    spec = mujoco.MjSpec.from_string(_urdf_for_mujoco(robot))
    spec.option.timestep = timestep
    for body in spec.bodies:
        body.gravcomp = 1.0
    for g in spec.geoms:
        on_table = g.parent.name in _ON_TABLE
        g.contype, g.conaffinity = _ROBOT, 0 if on_table else _WORLD
    tool = next(b for b in spec.bodies if b.name == "tool0")
    L, R = float(robot.cfg.tool_length), float(robot.cfg.tool_radius)
    cyl = tool.add_geom()
    cyl.name = "tool"
    cyl.type = mujoco.mjtGeom.mjGEOM_CYLINDER
    cyl.size = [R, 0.5 * max(L, 1e-6), 0.0]
    cyl.pos = [0.0, 0.0, 0.5 * L]
    cyl.contype, cyl.conaffinity = _ROBOT, _WORLD
    table = spec.worldbody.add_geom()
    table.name = "table"
    table.type = mujoco.mjtGeom.mjGEOM_PLANE
    table.size = [2.0, 2.0, 0.1]
    table.contype, table.conaffinity = _WORLD, 0
    table.conaffinity = _ROBOT
    for k, c in enumerate(np.asarray(capsules, float).reshape(-1, 7)):
        g = spec.worldbody.add_geom()
        g.name = f"obstacle {k}"
        g.type = mujoco.mjtGeom.mjGEOM_CAPSULE
        g.fromto = [*c[:3], *c[3:6]]
        g.size = [float(c[6]), 0.0, 0.0]
        g.contype, g.conaffinity = _WORLD, _ROBOT
    for kind in ("position", "velocity"):  # ctrl[:6] positions, ctrl[6:] velocities
        for j in spec.joints:
            a = spec.add_actuator()
            a.name = f"{j.name} {kind}"
            a.trntype = mujoco.mjtTrn.mjTRN_JOINT
            a.target = j.name
            if kind == "position":
                a.set_to_position(kp=kp)
            else:
                a.set_to_velocity(kv=kv)
    model = spec.compile()
    return model, mujoco.MjData(model)


def simulate_motion(
    robot: UR5,
    motion: Motion,
    capsules: np.ndarray,
    kp: float,
    kv: float,
    timestep: float,
) -> SimResult:
    """Track ``motion`` in MuJoCo among ``capsules [N, 7]`` and the table (see module doc)."""
    import mujoco

    model, data = _build(robot, capsules, kp, kv, timestep)
    q_ref = motion.positions
    data.qpos[:] = q_ref[0]
    data.qvel[:] = 0.0
    data.ctrl[:] = np.concatenate([q_ref[0], motion.velocities[0]])
    mujoco.mj_forward(model, data)
    sub = max(1, round(1.0 / (motion.rate_hz * timestep)))
    err, touched, steps = [], set(), 0
    contacts, deepest = 0, 0.0

    def name(g: int) -> str:
        n = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)
        return n or mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, model.geom_bodyid[g])

    for k in range(len(q_ref)):
        data.ctrl[:] = np.concatenate([q_ref[k], motion.velocities[k]])
        for _ in range(sub):
            mujoco.mj_step(model, data)
            steps += 1
            if data.ncon:
                contacts += 1
                for c in data.contact[: data.ncon]:
                    touched.add(f"{name(c.geom1)}|{name(c.geom2)}")
                    deepest = min(deepest, float(c.dist))
        err.append(np.abs(data.qpos - q_ref[k]))  # the set point of this period
    e = np.asarray(err)
    return SimResult(
        float(e.max()), float(np.sqrt((e**2).mean())), contacts, sorted(touched), steps, deepest
    )
