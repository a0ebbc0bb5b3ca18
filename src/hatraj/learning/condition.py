"""The network's condition: start joints, 9-D goal pose, capsule obstacles (and the IK goal).

Shapes: a :class:`Condition` holds ``S`` scenes (``q_start [S, 6]`` rad, ``goal_pose9
[S, 9]``, ``capsules [S, N, 7]`` m with ``capsule_mask [S, N]``, ``q_goal [S, 6]`` rad).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch

__all__ = ["Condition", "EpsFn"]

EpsFn = Callable[[torch.Tensor, torch.Tensor, "Condition"], torch.Tensor]


@dataclasses.dataclass
class Condition:
    """Raw (unnormalized) conditions of ``S`` scenes: ``q_start [S, 6]`` rad,
    ``goal_pose9 [S, 9]``, ``capsules [S, N, 7]`` m, ``capsule_mask [S, N]``, and the IK goal
    configuration ``q_goal [S, 6]`` rad (the max-manipulability valid IK solution: used by
    models trained with ``model.condition_q_goal``, ``diffusion.inpaint_goal`` or the
    ``residual`` parameterization; ignored otherwise)."""

    q_start: torch.Tensor
    goal_pose9: torch.Tensor
    capsules: torch.Tensor
    capsule_mask: torch.Tensor
    q_goal: torch.Tensor

    def __post_init__(self) -> None:
        S = self.q_start.shape[0]
        for name, shape in (("q_start", (S, 6)), ("goal_pose9", (S, 9)), ("q_goal", (S, 6))):
            if tuple(getattr(self, name).shape) != shape:
                raise ValueError(
                    f"{name} must be {list(shape)}, got {list(getattr(self, name).shape)}"
                )
        if self.capsules.ndim != 3 or self.capsules.shape[0] != S or self.capsules.shape[2] != 7:
            raise ValueError(f"capsules must be [{S}, N, 7], got {list(self.capsules.shape)}")
        if tuple(self.capsule_mask.shape) != tuple(self.capsules.shape[:2]):
            raise ValueError("capsule_mask must be [S, N] like capsules")

    @property
    def scenes(self) -> int:
        return int(self.q_start.shape[0])

    def repeat(self, n: int) -> Condition:
        """Each scene repeated ``n`` times (scene-major): ``S`` -> ``S * n``."""
        return Condition(*(t.repeat_interleave(n, dim=0) for t in dataclasses.astuple(self)))

    def to(self, device: torch.device | str, dtype: torch.dtype = torch.float32) -> Condition:
        return Condition(
            q_start=self.q_start.to(device, dtype),
            goal_pose9=self.goal_pose9.to(device, dtype),
            capsules=self.capsules.to(device, dtype),
            capsule_mask=self.capsule_mask.to(device),
            q_goal=self.q_goal.to(device, dtype),
        )

    @classmethod
    def from_scenes(cls, scenes: Sequence[Any], q_goal: np.ndarray | None = None) -> Condition:
        """Conditions of :class:`hatraj.data.scene.Scene` objects, capsules zero-padded + mask;
        ``q_goal [S, 6]`` (rad) defaults to zeros (for models that do not use it)."""
        n_max = max(len(s.capsules) for s in scenes)
        caps = torch.zeros(len(scenes), n_max, 7)
        mask = torch.zeros(len(scenes), n_max, dtype=torch.bool)
        for i, s in enumerate(scenes):
            caps[i, : len(s.capsules)] = torch.as_tensor(s.capsules, dtype=torch.float32)
            mask[i, : len(s.capsules)] = True
        qg = np.zeros((len(scenes), 6)) if q_goal is None else np.asarray(q_goal, float)
        return cls(
            q_start=torch.as_tensor(np.stack([s.q_start for s in scenes]), dtype=torch.float32),
            goal_pose9=torch.as_tensor(
                np.stack([s.goal_pose9 for s in scenes]), dtype=torch.float32
            ),
            capsules=caps,
            capsule_mask=mask,
            q_goal=torch.as_tensor(qg, dtype=torch.float32).reshape(len(scenes), 6),
        )

    @classmethod
    def from_batch(cls, batch: dict[str, torch.Tensor]) -> Condition:
        return cls(
            q_start=batch["q_start"],
            goal_pose9=batch["goal_pose9"],
            capsules=batch["capsules"],
            capsule_mask=batch["capsule_mask"],
            q_goal=batch["q_goal"],
        )
