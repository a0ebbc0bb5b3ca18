"""Tiny numpy/torch dispatch so each geometric formula is written once.

The kinematics and distance code is written against the common subset of numpy and torch
(``@``, ``cos``, ``stack(..., axis=)``, ``where``, ``clip``...). ``xp(x)`` returns the module
that owns ``x``; ``const(a, like)`` moves a float64 numpy constant to ``like``'s dtype/device.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

Array = Any  # np.ndarray | torch.Tensor

# (id, dtype, device) -> (source array kept alive so its id is never reused, tensor copy)
_CACHE: dict[tuple[int, Any, Any], tuple[np.ndarray, Any]] = {}


def _torch() -> Any:
    # torch is only looked up, never imported here: numpy-only work (data generation
    # workers) does not pay torch's import time, and a tensor implies torch is loaded
    return sys.modules.get("torch")


def xp(x: Array) -> Any:
    """The array module (``numpy`` or ``torch``) that ``x`` belongs to."""
    torch = _torch()
    return torch if torch is not None and isinstance(x, torch.Tensor) else np


def const(a: np.ndarray, like: Array) -> Array:
    """``a`` as an array of ``like``'s kind, dtype and device.

    Torch copies are cached by the identity of ``a``: pass long-lived constants only.
    """
    torch = _torch()
    if torch is not None and isinstance(like, torch.Tensor):
        key = (id(a), like.dtype, like.device)
        hit = _CACHE.get(key)
        if hit is None:
            hit = (a, torch.as_tensor(a, dtype=like.dtype, device=like.device))
            _CACHE[key] = hit
        return hit[1]
    return a.astype(like.dtype, copy=False) if like.dtype != a.dtype else a


def is_tensor(x: Array) -> bool:
    torch = _torch()
    return torch is not None and isinstance(x, torch.Tensor)
