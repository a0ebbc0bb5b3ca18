"""Robot layer: the UR5 from ``example-robot-data`` behind Pinocchio (:mod:`.ur5`), batched
forward kinematics, capsule geometry fitted to the collision meshes, the collision model
(validity and the guidance cost ``C(q)``), the exact mesh check (coal) and DLS IK."""
