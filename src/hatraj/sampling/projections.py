"""Projections the sampling loop applies as hooks: the imposed ends (waypoint 0 = q_start,
the last = q_goal when inpainting), the joint-limit clamp and the smoothing projection onto
the lowest sine modes; :class:`TrajectorySpace` holds them for one batch of candidates.

Shapes: ``q [B, T, 6]`` rad; network space ``x [B, T, 6]``.
"""

from __future__ import annotations

import numpy as np
import torch

from hatraj.learning.condition import Condition
from hatraj.learning.datamodule import FeatureNormalizer, straight_line
from hatraj.learning.sine_modes import smoothing_projection

__all__ = ["TrajectorySpace", "smoothing_projection"]


class TrajectorySpace:
    """The network space of ``B = S * n`` candidates: conversion to rad, the imposed ends
    (waypoint 0 = q_start; the last = q_goal when ``inpaint_goal``) and the joint-limit
    projection (onto ``limits``: ``(lower [6], upper [6])`` rad, the robot's joint limits;
    none when None), for a repeated condition ``rep`` and horizon ``T``."""

    def __init__(
        self,
        normalizer: FeatureNormalizer,
        rep: Condition,
        horizon: int,
        inpaint_goal: bool,
        smooth_modes: int = 0,
        limits: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        self.normalizer, self.rep, self.inpaint_goal = normalizer, rep, inpaint_goal
        dev, dt = rep.q_start.device, rep.q_start.dtype
        self.limits = (
            None
            if limits is None
            else tuple(torch.as_tensor(np.asarray(b), dtype=dt, device=dev) for b in limits)
        )
        self.smooth_modes = smooth_modes
        line = straight_line(rep.q_start, rep.q_goal, horizon)
        self.ref = normalizer.encode(line, rep.q_start, rep.q_goal)  # [B, T, 6]

    def decode(self, x: torch.Tensor) -> torch.Tensor:
        return self.normalizer.decode(x, self.rep.q_start, self.rep.q_goal)

    def encode(self, q: torch.Tensor) -> torch.Tensor:
        return self.normalizer.encode(q, self.rep.q_start, self.rep.q_goal)

    def impose(self, x: torch.Tensor) -> torch.Tensor:
        """Set the fixed waypoints (in place) and return ``x``."""
        x[:, 0] = self.ref[:, 0]
        if self.inpaint_goal:
            x[:, -1] = self.ref[:, -1]
        return x

    def smooth(self, x: torch.Tensor) -> torch.Tensor:
        """The smoothing projection (:func:`smoothing_projection`, ``smooth_modes`` sine
        modes; identity when 0) in network space."""
        if self.smooth_modes <= 0:
            return x
        return self.encode(smoothing_projection(self.decode(x), self.smooth_modes))

    def clamp(self, x: torch.Tensor) -> torch.Tensor:
        """Project onto the joint limits (in rad) and return network space."""
        if self.limits is None:
            return x
        return self.encode(torch.clamp(self.decode(x), *self.limits))

    def project(self, x: torch.Tensor) -> torch.Tensor:
        """Ends imposed, smoothed, then clamped to the joint limits (network space)."""
        return self.clamp(self.smooth(self.impose(x)))
