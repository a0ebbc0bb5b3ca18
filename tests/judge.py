"""An independent judge of validity for tests: Pinocchio's URDF collision meshes through
coal, written without the project's collision code (the capsule model and MeshChecker)."""

import coal
import numpy as np
import pinocchio as pin


def judge_trajectory(collision, traj, capsules) -> tuple[float, float]:
    """``(smallest self distance over the SRDF-filtered mesh pairs, smallest distance of a
    link mesh to a human capsule)`` in m over ``traj [T, 6]`` densified at the project's
    resolution (the tool capsule and the table are not judged here)."""
    robot = collision.robot
    gm = robot.collision_model.copy()
    gm.addAllCollisionPairs()
    pin.removeCollisionPairs(robot.model, gm, str(robot.srdf_path))
    gd = pin.GeometryData(gm)
    data = robot.model.createData()
    req = coal.DistanceRequest()
    caps = []
    for c in np.asarray(capsules, dtype=float).reshape(-1, 7):
        a, b, r = c[:3], c[3:6], c[6]
        axis = (b - a) / np.linalg.norm(b - a)
        rot = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), axis).matrix()
        caps.append(
            (coal.Capsule(r, float(np.linalg.norm(b - a))), coal.Transform3s(rot, 0.5 * (a + b)))
        )
    self_min = env_min = np.inf
    for q in collision.densify(np.asarray(traj, dtype=float)[None])[0]:
        pin.computeDistances(robot.model, data, gm, gd, q)
        self_min = min(self_min, min(d.min_distance for d in gd.distanceResults))
        for g, geom in enumerate(gm.geometryObjects):
            tf = coal.Transform3s(gd.oMg[g].rotation, gd.oMg[g].translation)
            for shape, ctf in caps:
                res = coal.DistanceResult()
                env_min = min(env_min, coal.distance(geom.geometry, tf, shape, ctf, req, res))
    return float(self_min), float(env_min)
