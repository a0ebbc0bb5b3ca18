"""Build the shared components (robot, collision model) from a ``params.yaml`` dict."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from hatraj.core.config import CollisionConfig, RobotConfig, from_params
from hatraj.robot.collision import CollisionModel, RobotCapsules
from hatraj.robot.ur5 import UR5

__all__ = ["make_collision_model", "make_robot"]

_ROBOTS: dict[RobotConfig, UR5] = {}


def make_robot(params: Mapping[str, Any]) -> UR5:
    """The UR5 for ``params['robot']`` (cached per config: model loading reads meshes)."""
    cfg = from_params(RobotConfig, params.get("robot"), "robot")
    if cfg not in _ROBOTS:
        _ROBOTS[cfg] = UR5(cfg)
    return _ROBOTS[cfg]


def make_collision_model(
    params: Mapping[str, Any], caps: RobotCapsules | None = None
) -> CollisionModel:
    """The collision model for ``params['robot']`` and ``params['collision']`` (``caps``:
    its capsules, fitted before, e.g. in a parent process; see :class:`CollisionModel`)."""
    return CollisionModel(
        make_robot(params),
        from_params(CollisionConfig, params.get("collision"), "collision"),
        caps,
    )
