"""The sine modes of a trajectory's deviation from its own joint line: the smoothing
projection the planner applies to its candidates (:mod:`hatraj.sampling.projections`) and the
jerk loss can measure on (``jerk.modes``). Shapes: ``q [B, T, 6]`` rad.
"""

from __future__ import annotations

import math

import torch

from hatraj.learning.datamodule import straight_line

__all__ = ["smoothing_projection"]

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
