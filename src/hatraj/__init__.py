"""hatraj: human-aware UR5 trajectories (diffusion, consistency distillation, evaluation).

Layers, imports only downward: ``core`` (params, I/O, progress) -> ``robot`` (UR5,
kinematics, collision, IK) -> ``data`` (scenes, OMPL planning, dataset) -> ``learning``
(networks, DDPM / consistency LightningModules, training) -> ``sampling`` (one loop, a step
per method, guidance and projections as hooks) -> ``planner`` (the user's :class:`Planner`,
baselines, selection, refinement) -> ``evaluation`` -> ``tracking`` (MLflow) -> ``cli``.
See ``docs/architecture.md``. ``hatraj.Planner`` and ``hatraj.load_params`` load on first use.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["Planner", "Scene", "load_params"]

_LAZY = {
    "Planner": "hatraj.planner.planner",
    "Scene": "hatraj.data.scene",
    "load_params": "hatraj.core.config",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'hatraj' has no attribute {name!r}")
