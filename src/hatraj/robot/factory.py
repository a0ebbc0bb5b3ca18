"""Build the shared components (robot, collision model) from their typed params sections."""

from __future__ import annotations

from hatraj.core.config import CollisionConfig, RobotConfig
from hatraj.robot.collision import CollisionModel, RobotCapsules
from hatraj.robot.ur5 import UR5

__all__ = ["make_collision_model", "make_robot"]

_ROBOTS: dict[RobotConfig, UR5] = {}


def make_robot(robot: RobotConfig) -> UR5:
    """The UR5 for ``robot:`` (cached per config: model loading reads meshes)."""
    if not isinstance(robot, RobotConfig):
        raise TypeError(f"make_robot takes a RobotConfig (params.robot), got {type(robot)}")
    if robot not in _ROBOTS:
        _ROBOTS[robot] = UR5(robot)
    return _ROBOTS[robot]


def make_collision_model(
    robot: RobotConfig, collision: CollisionConfig, caps: RobotCapsules | None = None
) -> CollisionModel:
    """The collision model for ``robot:`` and ``collision:`` (``caps``: its capsules,
    fitted before, e.g. in a parent process; see :class:`CollisionModel`)."""
    if not isinstance(collision, CollisionConfig):
        raise TypeError(
            f"make_collision_model takes a CollisionConfig (params.collision), "
            f"got {type(collision)}"
        )
    return CollisionModel(make_robot(robot), collision, caps)
