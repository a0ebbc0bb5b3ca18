"""One config system: ``params.yaml`` sections read into typed, validated dataclasses.

Every tunable number lives in ``params.yaml``; the section dataclasses (``sections_data``,
``sections_learning``, ``sections_planning``) declare the types and the allowed ranges,
never default values, so nothing can hide from ``params.yaml``. A bad value
raises :class:`ConfigError` naming the ``section.key`` and what is expected.
"""

from __future__ import annotations

import dataclasses
import json
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from hatraj.core.sections_data import (
    BOUNDARIES,
    CollisionConfig,
    FamiliesConfig,
    GenerateConfig,
    IKConfig,
    MotionsConfig,
    MovingConfig,
    ObservationConfig,
    RobotConfig,
    SceneConfig,
    SplitConfig,
)
from hatraj.core.sections_learning import (
    DiffusionConfig,
    DistillConfig,
    GuidanceConfig,
    JerkConfig,
    ModelConfig,
    TrainConfig,
    TrainerConfig,
)
from hatraj.core.sections_planning import (
    CorrectionConfig,
    EvaluateConfig,
    ExecutionConfig,
    FollowConfig,
    MonitorConfig,
    PlannerConfig,
    RefineConfig,
    SmoothingConfig,
    ViewerConfig,
)
from hatraj.core.typed import ConfigError, _require, from_params

__all__ = [
    "BOUNDARIES",
    "CollisionConfig",
    "ConfigError",
    "CorrectionConfig",
    "DiffusionConfig",
    "DistillConfig",
    "EvaluateConfig",
    "FamiliesConfig",
    "GenerateConfig",
    "GuidanceConfig",
    "IKConfig",
    "JerkConfig",
    "ModelConfig",
    "MonitorConfig",
    "Params",
    "PlannerConfig",
    "RefineConfig",
    "RobotConfig",
    "SceneConfig",
    "SmoothingConfig",
    "SplitConfig",
    "TrainConfig",
    "TrainerConfig",
    "ViewerConfig",
    "apply_overrides",
    "check_params",
    "from_params",
    "load_params",
    "paper_formulation",
]


def load_params(path: str | Path = "params.yaml") -> dict[str, Any]:
    """Read ``params.yaml`` into a plain dict (one key per component section)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(
            f"{path}: params file not found (give an existing file to --params, or leave "
            "--params out: a checkpoint carries its own params)"
        )
    with path.open() as fh:
        data = yaml.safe_load(fh)
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of sections, got {type(data).__name__}")
    return data


@dataclasses.dataclass(frozen=True)
class Params:
    """The whole ``params.yaml``: one typed section per component (the root model). Built by
    :func:`check_params`; every stage validates all of it first, so a bad value anywhere is
    named before any work starts."""

    robot: RobotConfig
    collision: CollisionConfig
    scene: SceneConfig
    families: FamiliesConfig
    ik: IKConfig
    generate: GenerateConfig
    split: SplitConfig
    jerk: JerkConfig
    model: ModelConfig
    diffusion: DiffusionConfig
    guidance: GuidanceConfig
    trainer: TrainerConfig
    train: TrainConfig
    distill: DistillConfig
    consistency_guidance: GuidanceConfig
    smoothing: SmoothingConfig
    refine: RefineConfig
    correction: CorrectionConfig
    evaluate: EvaluateConfig
    viewer: ViewerConfig
    execution: ExecutionConfig
    planner: PlannerConfig
    monitor: MonitorConfig
    moving: MovingConfig
    motions: MotionsConfig
    observation: ObservationConfig
    follow: FollowConfig

    def section(self, name: str) -> dict[str, Any]:
        """Section ``name`` as plain JSON values (lists for tuples), e.g. what a checkpoint
        stores, a dataset hash covers and MLflow logs."""
        return json.loads(json.dumps(dataclasses.asdict(getattr(self, name))))

    def sections(self, names: typing.Iterable[str]) -> dict[str, dict[str, Any]]:
        """``{name: self.section(name)}`` for each of ``names``."""
        return {n: self.section(n) for n in names}

    def as_dict(self) -> dict[str, dict[str, Any]]:
        """Every section as plain JSON values: a ``params.yaml`` mapping (what a checkpoint
        carries for planning)."""
        return self.sections(f.name for f in dataclasses.fields(self))


def paper_formulation(params: Mapping[str, Any]) -> dict[str, Any]:
    """A copy of a loaded ``params.yaml`` mapping switched to the paper's own formulation:
    pose condition only (no IK goal configuration), absolute trajectories, no goal
    inpainting, no refinement or smoothing projection, the paper's jerk term on the raw
    estimate (lambda 1e-9), Algorithm 2 with M = 4 guided consistency steps (evenly spaced
    over the schedule's K steps)."""
    p = json.loads(json.dumps(dict(params)))
    p["model"]["condition_q_goal"] = False
    p["diffusion"]["parameterization"] = "absolute"
    p["diffusion"]["inpaint_goal"] = False
    p["refine"]["enabled"] = False
    p["smoothing"]["modes"] = 0
    p["jerk"]["modes"] = 0
    p["jerk"]["lambda_jerk"] = 1.0e-9
    K = int(p["diffusion"]["steps"])  # M = 4 evenly spaced: [199, 132, 66, 0] for K = 200
    p["distill"]["sample_timesteps"] = [int((K - 1) * (3 - i) / 3) for i in range(4)]
    p["consistency_guidance"].update(scale=0.5, last_steps=-1)
    return p


def apply_overrides(params: Mapping[str, Any], items: typing.Iterable[str]) -> dict[str, Any]:
    """A copy of a loaded ``params.yaml`` mapping with each ``section.key=value`` set (the
    value parsed as YAML, as ``dvc exp run -S`` spells it); an unknown section or key, or an
    item without ``=``, is a :class:`ConfigError` naming it (types and ranges are checked by
    :func:`check_params`)."""
    p = json.loads(json.dumps(dict(params)))
    for item in items:
        key, eq, value = item.partition("=")
        section, _, name = key.partition(".")
        if not eq or not name:
            raise ConfigError(f"override {item!r}: expected section.key=value")
        if section not in p or not isinstance(p[section], dict) or name not in p[section]:
            raise ConfigError(f"override {item!r}: unknown key {key} (see params.yaml)")
        p[section][name] = yaml.safe_load(value)
    return p


def check_params(params: Mapping[str, Any]) -> Params:
    """Validate every section of a loaded ``params.yaml`` (unknown or missing sections and
    keys, types, ranges) into :class:`Params`; raises :class:`ConfigError` naming
    ``section.key``."""
    if not isinstance(params, Mapping):
        raise ConfigError(f"params.yaml: expected a mapping of sections, got {type(params)}")
    hints = typing.get_type_hints(Params)
    names = [f.name for f in dataclasses.fields(Params)]
    unknown = sorted(set(params) - set(names))
    if unknown:
        raise ConfigError(
            f"params.yaml: unknown section(s) {', '.join(unknown)}; allowed: {', '.join(names)}"
        )
    out = Params(**{n: from_params(hints[n], params.get(n), n) for n in names})
    _require(
        out.follow.warm_timestep < out.diffusion.steps,
        "follow.warm_timestep",
        f"must be < diffusion.steps ({out.diffusion.steps}): the timestep the previous plan "
        "is noised to",
    )
    return out
