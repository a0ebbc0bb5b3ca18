"""The sine modes of a trajectory's deviation from its own joint line: the smoothing
projection the planner applies to its candidates (:mod:`hatraj.sampling.projections`) and the
jerk loss can measure on (``jerk.modes``). Shapes: ``q [B, T, 6]`` rad.
"""

from __future__ import annotations

import math

import torch

from hatraj.learning.datamodule import straight_line

__all__ = ["sine_basis", "smoothing_projection"]

_SINE_BASES: dict[tuple[int, int, str, torch.dtype], torch.Tensor] = {}


def sine_basis(horizon: int, modes: int, device=None, dtype=torch.float64) -> torch.Tensor:
    """``S [T-2, modes]``: the lowest ``modes`` sine modes ``sin(pi k j / (T-1))`` on the
    interior waypoints ``j = 1 .. T-2`` (DST-I), orthonormal columns; every mode is 0 at
    both ends. They are the eigenvectors of the second-difference operator with fixed ends,
    ordered from the smoothest."""
    if not 1 <= modes <= horizon - 2:
        raise ValueError(f"modes must be in [1, horizon - 2 = {horizon - 2}], got {modes}")
    j = torch.arange(1, horizon - 1, dtype=torch.float64)
    k = torch.arange(1, modes + 1, dtype=torch.float64)
    basis = torch.sin(math.pi * j[:, None] * k[None, :] / (horizon - 1))
    return (basis * math.sqrt(2.0 / (horizon - 1))).to(device, dtype)


def _sine_projector(horizon: int, modes: int, device, dtype) -> torch.Tensor:
    """``P = S S^T [T-2, T-2]``: orthogonal projection of the interior waypoints onto the
    lowest ``modes`` sine modes (:func:`sine_basis`)."""
    key = (horizon, modes, str(device), dtype)
    if key not in _SINE_BASES:
        basis = sine_basis(horizon, modes)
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
