"""Projections the sampling loop applies as hooks: the imposed ends (waypoint 0 = q_start,
the last = q_goal when inpainting), the joint-limit clamp and the smoothing projection onto
the lowest sine modes; :class:`TrajectorySpace` holds them for one batch of candidates.

Shapes: ``q [B, T, 6]`` rad; network space ``x [B, T, 6]``.
"""

from __future__ import annotations

import math

import torch

from hatraj.learning.condition import Condition
from hatraj.learning.datamodule import FeatureNormalizer, straight_line

__all__ = ["TrajectorySpace", "smoothing_projection"]

_SINE_BASES: dict[tuple[int, int, str, torch.dtype], torch.Tensor] = {}


def _sine_projector(horizon: int, modes: int, device, dtype) -> torch.Tensor:
    """``P = S S^T [T-2, T-2]``: orthogonal projection of the interior waypoints onto the
    lowest ``modes`` sine modes ``sin(pi k j / (T-1))`` (DST-I; every mode is 0 at both
    ends)."""
    key = (horizon, modes, str(device), dtype)
    if key not in _SINE_BASES:
        j = torch.arange(1, horizon - 1, dtype=torch.float64)
        k = torch.arange(1, modes + 1, dtype=torch.float64)
        basis = torch.sin(math.pi * j[:, None] * k[None, :] / (horizon - 1))
        basis = basis * math.sqrt(2.0 / (horizon - 1))  # orthonormal columns
        _SINE_BASES[key] = (basis @ basis.T).to(device, dtype)
    return _SINE_BASES[key]


def smoothing_projection(q: torch.Tensor, modes: int) -> torch.Tensor:
    """Low-pass copy of ``q [B, T, 6]`` (rad): the deviation of each trajectory from the
    joint line between its own first and last waypoints keeps only its lowest ``modes``
    sine modes. Both ends are kept exactly; ``modes >= T - 2`` (or 0) returns ``q``
    unchanged. Removes the high-frequency residue of few-step sampling, which dominates
    jerk (mode k adds jerk ~ (k pi / ((T-1) dt))^3 times its amplitude)."""
    if q.ndim != 3 or q.shape[-1] != 6:
        raise ValueError(f"q must be [batch, horizon, 6], got {tuple(q.shape)}")
    T = q.shape[1]
    if modes <= 0 or modes >= T - 2:
        return q
    line = straight_line(q[:, 0], q[:, -1], T)
    dev = q[:, 1:-1] - line[:, 1:-1]  # [B, T-2, 6]
    proj = _sine_projector(T, modes, q.device, q.dtype)
    out = q.clone()
    out[:, 1:-1] = line[:, 1:-1] + torch.einsum("ij,bjd->bid", proj, dev)
    return out


class TrajectorySpace:
    """The network space of ``B = S * n`` candidates: conversion to rad, the imposed ends
    (waypoint 0 = q_start; the last = q_goal when ``inpaint_goal``) and the joint-limit
    projection, for a repeated condition ``rep`` and horizon ``T``."""

    def __init__(
        self,
        normalizer: FeatureNormalizer,
        rep: Condition,
        horizon: int,
        inpaint_goal: bool,
        smooth_modes: int = 0,
    ) -> None:
        self.normalizer, self.rep, self.inpaint_goal = normalizer, rep, inpaint_goal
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
        """Project onto the joint limits [-pi, pi] (in rad) and return network space."""
        return self.encode(self.decode(x).clamp(-math.pi, math.pi))

    def project(self, x: torch.Tensor) -> torch.Tensor:
        """Ends imposed, smoothed, then clamped to the joint limits (network space)."""
        return self.clamp(self.smooth(self.impose(x)))
