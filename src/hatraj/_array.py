"""Tiny numpy/torch dispatch so each geometric formula is written once.

The kinematics and distance code is written against the common subset of numpy and torch
(``@``, ``cos``, ``stack(..., axis=)``, ``where``, ``clip``...). ``xp(x)`` returns the module
that owns ``x``; ``const(a, like)`` moves a float64 numpy constant to ``like``'s dtype/device.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

Array = Any  # np.ndarray | torch.Tensor

# (id, dtype, device) -> (source array kept alive so its id is never reused, tensor copy)
_CACHE: dict[tuple[int, Any, Any], tuple[np.ndarray, torch.Tensor]] = {}


def xp(x: Array) -> Any:
    """The array module (``numpy`` or ``torch``) that ``x`` belongs to."""
    return torch if isinstance(x, torch.Tensor) else np


def const(a: np.ndarray, like: Array) -> Array:
    """``a`` as an array of ``like``'s kind, dtype and device.

    Torch copies are cached by the identity of ``a``: pass long-lived constants only.
    """
    if isinstance(like, torch.Tensor):
        key = (id(a), like.dtype, like.device)
        hit = _CACHE.get(key)
        if hit is None:
            hit = (a, torch.as_tensor(a, dtype=like.dtype, device=like.device))
            _CACHE[key] = hit
        return hit[1]
    return a.astype(like.dtype, copy=False) if like.dtype != a.dtype else a


def is_tensor(x: Array) -> bool:
    return isinstance(x, torch.Tensor)
