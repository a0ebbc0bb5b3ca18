"""What a user would pick instead of the learned planner, on the same scenes and checks.

- ``ik_line``: the IK goal + the straight joint line;
- ``ik_line_refined``: the same line through the planner's refinement
  (:func:`hatraj.planner.refinement.refine_trajectories`, same cost and budget): the control
  that no learned planner may skip;
- ``rrtconnect``: IK + OMPL RRTConnect + shortcut (first solution) in the joint limits;
- ``rrtstar``: IK + OMPL RRT* with the dataset's iteration budget, in its joint box
  (``generate.search_range_deg``): the dataset's planner.

Each returns candidates ``[n, T, 6]`` (rad; ``n = 0`` when it finds nothing), resampled to
T waypoints with ``generate.resample``; times include IK.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import torch

from hatraj.core.config import GenerateConfig, IKConfig, RefineConfig
from hatraj.data.ompl_planning import plan_path
from hatraj.data.scene import Scene
from hatraj.data.trajectory import resample_path
from hatraj.learning.condition import Condition
from hatraj.learning.datamodule import straight_line
from hatraj.planner.refinement import refine_trajectories
from hatraj.robot.collision import CollisionModel
from hatraj.robot.ik import solve_ik
from hatraj.sampling import constraint_cost

__all__ = ["BASELINES", "BaselinePlanner", "baseline_planner"]

BASELINES = ("ik_line", "ik_line_refined", "rrtconnect", "rrtstar")
BaselinePlanner = Callable[[Scene], np.ndarray]  # scene -> candidates [n, T, 6] (rad)


def baseline_planner(
    name: str,
    collision: CollisionModel,
    ik_cfg: IKConfig,
    gen: GenerateConfig,
    rrtconnect_iterations: int,
    seed: int,
    refine_cfg: RefineConfig | None = None,
    rrtconnect_range: float = 0.0,
) -> BaselinePlanner:
    """The baseline ``name`` (one of :data:`BASELINES`) as a scene -> candidates function;
    ``rrtconnect_range``: RRTConnect's extension length (rad, 0 = OMPL's default)."""
    if name not in BASELINES:
        raise ValueError(f"baseline must be one of {BASELINES}, got {name!r}")
    if name == "ik_line_refined" and refine_cfg is None:
        raise ValueError("ik_line_refined needs the refine config")
    rng = np.random.default_rng(seed)
    T = gen.horizon

    def plan(scene: Scene) -> np.ndarray:
        ik = solve_ik(
            collision, scene.goal_position, scene.goal_rotation, ik_cfg, rng, scene.capsules
        )
        if not ik.success:
            return np.zeros((0, T, 6))
        if name in ("ik_line", "ik_line_refined"):
            qs = torch.as_tensor(scene.q_start, dtype=torch.float32)[None]
            qg = torch.as_tensor(ik.q, dtype=torch.float32)[None]
            line = straight_line(qs, qg, T)
            if name == "ik_line_refined":
                cond = Condition.from_scenes([scene], ik.q[None])
                line = refine_trajectories(
                    line,
                    constraint_cost(collision, cond),
                    refine_cfg,
                    limits=(collision.lower, collision.upper),
                )
            traj = line[0].double().numpy()
        else:
            a, b = (ik.q, scene.q_start) if gen.plan_reversed else (scene.q_start, ik.q)
            star = name == "rrtstar"
            out = plan_path(
                collision,
                scene.capsules,
                a,
                b,
                name,
                max_iterations=gen.rrtstar_iterations if star else rrtconnect_iterations,
                range_=gen.rrtstar_range if star else rrtconnect_range,
                goal_bias=gen.goal_bias,
                shortcut=not star,
                smooth_bspline=False,
                stop_at_first=not star,
                box=collision.box(math.radians(gen.search_range_deg)) if star else None,
            )
            if out.path is None:
                return np.zeros((0, T, 6))
            path = out.path[::-1] if gen.plan_reversed else out.path
            traj = resample_path(path, T, gen.resample)
        traj[0], traj[-1] = scene.q_start, ik.q
        return traj[None]

    return plan
