"""One config system: ``params.yaml`` sections read into typed, validated dataclasses.

Every tunable number lives in ``params.yaml``; the dataclasses here declare the types and the
allowed ranges, never default values, so nothing can hide from ``params.yaml``. A bad value
raises :class:`ConfigError` naming the ``section.key`` and what is expected.
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

__all__ = [
    "BOUNDARIES",
    "CollisionConfig",
    "ConfigError",
    "DiffusionConfig",
    "DistillConfig",
    "EvaluateConfig",
    "FamiliesConfig",
    "GenerateConfig",
    "GuidanceConfig",
    "IKConfig",
    "JerkConfig",
    "ModelConfig",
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

C = TypeVar("C")


class ConfigError(ValueError):
    """A ``params.yaml`` value is missing, unknown or out of range."""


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


def _coerce(value: Any, tp: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false (got {value!r})")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where} must be an integer (got {value!r})")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where} must be a number (got {value!r})")
        try:
            out = float(value)
        except OverflowError:
            out = math.inf
        if not math.isfinite(out):
            raise ConfigError(f"{where} must be finite (got {value!r})")
        return out
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where} must be a string (got {value!r})")
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where} must be a list (got {value!r})")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{where} must have {len(args)} entries (got {value!r})")
        return tuple(_coerce(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    if origin in (types.UnionType, typing.Union):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _coerce(value, a, where)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(" or ".join(errors))
    raise TypeError(f"unsupported config field type {tp!r} at {where}")


def from_params(cls: type[C], section: Mapping[str, Any] | None, name: str) -> C:
    """Build dataclass ``cls`` from ``params[name]``, checking names, types and ranges.

    Unknown keys and missing keys are errors (a typo must not silently fall back to a default).
    After construction ``cls.check(self)`` (if defined) validates ranges.
    """
    if section is None or not isinstance(section, Mapping):
        raise ConfigError(f"params.yaml: section '{name}' is missing or not a mapping")
    hints = typing.get_type_hints(cls)
    fields = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
    unknown = sorted(set(section) - set(fields))
    if unknown:
        raise ConfigError(
            f"params.yaml: unknown key(s) {', '.join(f'{name}.{k}' for k in unknown)}; "
            f"allowed: {', '.join(fields)}"
        )
    missing = [k for k in fields if k not in section]
    if missing:
        raise ConfigError(
            f"params.yaml: missing key(s) {', '.join(f'{name}.{k}' for k in missing)}"
        )
    kwargs = {k: _coerce(section[k], hints[k], f"params.yaml: {name}.{k}") for k in fields}
    obj = cls(**kwargs)
    check = getattr(obj, "check", None)
    if check is not None:
        check(name)
    return obj


def _require(cond: bool, where: str, msg: str) -> None:
    if not cond:
        raise ConfigError(f"params.yaml: {where} {msg}")


def _range(lo_hi: tuple[float, float], where: str, lo: float = -math.inf) -> None:
    _require(lo_hi[0] <= lo_hi[1], where, f"must be [low, high] with low <= high (got {lo_hi})")
    _require(lo_hi[0] >= lo, where, f"must be >= {lo} (got {lo_hi})")


@dataclasses.dataclass(frozen=True)
class RobotConfig:
    """``robot:`` the UR5 with its F/T sensor and contact plate (metres)."""

    urdf: str  # file name inside example-robot-data's ur_description/urdf
    srdf: str  # file name inside ur_description/srdf (self-collision pairs)
    tool_length: float  # EE frame = tool0 translated this far along tool0's z (F/T + plate)
    tool_radius: float  # radius of the F/T sensor + plate cylinder (tool0 -> EE)
    tool_cover_face: float  # m the fast model's cover may reach in front of the plate face
    tool_cover_back: float  # m it may reach behind the flange face (z = 0 of tool0)
    tool_cover_rim: int  # capsules along each rim circle of the cover

    def check(self, name: str) -> None:
        _require(self.tool_length >= 0, f"{name}.tool_length", "must be >= 0")
        _require(self.tool_radius > 0, f"{name}.tool_radius", "must be > 0")
        for key in ("tool_cover_face", "tool_cover_back"):
            _require(getattr(self, key) > 0, f"{name}.{key}", "must be > 0 (m)")
        _require(self.tool_cover_rim >= 3, f"{name}.tool_cover_rim", "must be >= 3")


@dataclasses.dataclass(frozen=True)
class CollisionConfig:
    """``collision:`` validity checking and the differentiable constraint cost."""

    resolution: float  # max joint step (rad) between interpolated configurations
    clearance: float  # distance (m) a valid configuration keeps from obstacles/self/table
    cost_margin: float  # safety margin (m) of the guidance cost C(q): penalise d < margin
    self_weight: float  # weight of the self-collision term in C
    floor_weight: float  # weight of the table-penetration term in C
    capsules_per_link: int  # fast model: capsules fitted to each link's collision mesh
    capsule_padding: float  # m added to every fitted capsule's radius
    mesh_max_edge: float  # m, mesh triangles are subdivided to this edge length before fitting
    fit_cuts: tuple[float, ...]  # quantiles where a capsule's triangle group may be split
    exact_check: bool  # verdicts (dataset, strict check, start) on the real meshes (coal)
    margin_slack: float  # m a path leaving a start inside the clearance may close in by

    def check(self, name: str) -> None:
        _require(self.capsules_per_link >= 1, f"{name}.capsules_per_link", "must be >= 1")
        _require(self.capsule_padding >= 0, f"{name}.capsule_padding", "must be >= 0")
        _require(self.mesh_max_edge > 0, f"{name}.mesh_max_edge", "must be > 0 m")
        _require(
            len(self.fit_cuts) >= 1 and all(0 < c < 1 for c in self.fit_cuts),
            f"{name}.fit_cuts",
            "must be a non-empty list of quantiles in (0, 1)",
        )
        _require(
            0 <= self.margin_slack <= self.clearance,
            f"{name}.margin_slack",
            "must be in [0, collision.clearance] m",
        )
        _require(0 < self.resolution <= 0.5, f"{name}.resolution", "must be in (0, 0.5] rad")
        _require(self.clearance >= 0, f"{name}.clearance", "must be >= 0")
        _require(self.cost_margin >= 0, f"{name}.cost_margin", "must be >= 0")
        _require(self.self_weight >= 0, f"{name}.self_weight", "must be >= 0")
        _require(self.floor_weight >= 0, f"{name}.floor_weight", "must be >= 0")


@dataclasses.dataclass(frozen=True)
class SceneConfig:
    """``scene:`` the human-scene distribution (metres, degrees)."""

    torso_radius: float
    torso_distance: tuple[float, float]  # horizontal distance of torso bottom from base
    torso_azimuth_deg: tuple[float, float]  # azimuth of torso bottom around +x
    torso_bottom_height: tuple[float, float]
    torso_length: tuple[float, float]
    shoulder_offset_side: float  # shoulder distance to the side of the torso axis
    shoulder_offset_down: float  # shoulder distance below the torso top
    arm_types: tuple[tuple[float, float], ...]  # (upper arm, forearm) lengths per type
    upper_arm_radius: float
    forearm_radius: float
    shoulder_flexion_deg: tuple[float, float]
    shoulder_abduction_deg: tuple[float, float]
    elbow_flexion_deg: tuple[float, float]
    goal_offset: float  # goal distance from the hand toward the robot base axis
    extra_obstacles: int  # extra random capsules per scene
    extra_radius: tuple[float, float]
    extra_length: tuple[float, float]
    extra_distance: tuple[float, float]  # horizontal distance of extra capsule centres
    extra_height: tuple[float, float]  # height of extra capsule centres above the table
    max_start_tries: int  # rejection-sampling budget for a valid start configuration

    def check(self, name: str) -> None:
        _require(self.torso_radius > 0, f"{name}.torso_radius", "must be > 0")
        for key in (
            "torso_distance",
            "torso_azimuth_deg",
            "torso_bottom_height",
            "torso_length",
            "shoulder_flexion_deg",
            "shoulder_abduction_deg",
            "elbow_flexion_deg",
            "extra_radius",
            "extra_length",
            "extra_distance",
            "extra_height",
        ):
            _range(getattr(self, key), f"{name}.{key}")
        _require(len(self.arm_types) >= 1, f"{name}.arm_types", "needs at least one type")
        for i, (u, f) in enumerate(self.arm_types):
            _require(u > 0 and f > 0, f"{name}.arm_types[{i}]", "lengths must be > 0")
        _require(self.upper_arm_radius > 0, f"{name}.upper_arm_radius", "must be > 0")
        _require(self.forearm_radius > 0, f"{name}.forearm_radius", "must be > 0")
        _require(self.goal_offset >= 0, f"{name}.goal_offset", "must be >= 0")
        _require(self.extra_obstacles >= 0, f"{name}.extra_obstacles", "must be >= 0")
        _require(self.extra_radius[0] > 0, f"{name}.extra_radius", "must be > 0")
        _require(self.max_start_tries >= 1, f"{name}.max_start_tries", "must be >= 1")


BOUNDARIES = ("table", "self", "human", "tool")  # what a configuration can be near


@dataclasses.dataclass(frozen=True)
class FamiliesConfig:
    """``families:`` shifted scene families of the new-scene benchmark (``hatraj scenes
    --family``): ranges beyond the ``scene:`` ones the data is drawn from (metres,
    degrees); see :mod:`hatraj.data.families`."""

    wide_torso_distance: tuple[float, float]
    wide_torso_azimuth_deg: tuple[float, float]
    wide_shoulder_flexion_deg: tuple[float, float]
    wide_shoulder_abduction_deg: tuple[float, float]
    wide_elbow_flexion_deg: tuple[float, float]
    seated_torso_bottom_height: tuple[float, float]  # a seated person: pelvis below the top
    seated_torso_length: tuple[float, float]
    clutter_count: tuple[int, int]  # extra obstacles per scene (inclusive range)
    clutter_distance: tuple[float, float]  # horizontal distance of a shelf edge / post
    clutter_height: tuple[float, float]  # height of a shelf edge above the table
    shelf_length: tuple[float, float]
    shelf_radius: tuple[float, float]
    post_radius: tuple[float, float]
    post_height: tuple[float, float]
    second_person_distance: tuple[float, float]  # torso distance of a second person's arm
    near_distance: tuple[float, float]  # m: mesh distance of a near_start start
    near_kinds: tuple[str, ...]  # boundaries the near_start starts are near (in turn)

    def check(self, name: str) -> None:
        for f in dataclasses.fields(self):
            if f.name != "near_kinds":
                _range(getattr(self, f.name), f"{name}.{f.name}")
        _require(self.clutter_count[0] >= 1, f"{name}.clutter_count", "must be >= 1")
        _require(self.near_distance[0] > 0, f"{name}.near_distance", "must be > 0 m")
        _require(
            len(self.near_kinds) >= 1 and set(self.near_kinds) <= set(BOUNDARIES),
            f"{name}.near_kinds",
            f"must list boundaries among {', '.join(BOUNDARIES)}",
        )


@dataclasses.dataclass(frozen=True)
class IKConfig:
    """``ik:`` damped least-squares IK (the paper's ``errorIK`` and DLS step)."""

    damping: float  # lambda in (J^T J + lambda I)^-1 J^T e
    attempts: int  # random restarts, solved together as one batch
    max_iters: int
    step_limit: float  # max |dq| (rad) per joint per iteration (keeps DLS steps local)
    position_tol: float  # m
    orientation_tol: float  # rad
    dedup_tol: float  # rad, max joint difference for two solutions to be the same
    retry_attempts: int  # restarts of a second batch when the first finds no valid solution
    retry_max_iters: int  # iterations per attempt of that batch

    def check(self, name: str) -> None:
        _require(self.damping > 0, f"{name}.damping", "must be > 0")
        _require(self.retry_attempts >= 0, f"{name}.retry_attempts", "must be >= 0")
        _require(self.retry_max_iters >= 1, f"{name}.retry_max_iters", "must be >= 1")
        _require(self.attempts >= 1, f"{name}.attempts", "must be >= 1")
        _require(self.max_iters >= 1, f"{name}.max_iters", "must be >= 1")
        _require(self.step_limit > 0, f"{name}.step_limit", "must be > 0")
        _require(self.position_tol > 0, f"{name}.position_tol", "must be > 0")
        _require(self.orientation_tol > 0, f"{name}.orientation_tol", "must be > 0")
        _require(self.dedup_tol > 0, f"{name}.dedup_tol", "must be > 0")


@dataclasses.dataclass(frozen=True)
class GenerateConfig:
    """``generate:`` the RRT/RRT* dataset (paper section II-A)."""

    n_scenes: int  # scenes attempted; a scene yields at most one trajectory
    shard_size: int  # scenes per shard file (the unit of resumption and parallelism)
    seed: int
    workers: int  # processes; 0 = all cores
    rrt_fraction: float  # share of scenes planned with RRT (rest RRT*), paper 0.2
    horizon: int  # T waypoints after resampling
    plan_reversed: bool  # grow the tree from the goal (next to the human) to the start
    rrt_range: float  # RRT extension length (rad, Euclidean in joint space); 0 = OMPL default
    rrtstar_range: float  # RRT* extension length (rad); 0 = OMPL default
    goal_bias: float
    rrt_max_iterations: int  # RRT gives up after this many iterations
    rrtstar_iterations: int  # RRT* deterministic budget (iterations)
    shortcut: bool  # OMPL PathSimplifier.reduceVertices (random shortcuts) on the raw path
    smooth_bspline: bool  # OMPL PathSimplifier.smoothBSpline (checked)
    resample: str  # keep_vertices (a valid path stays valid) | uniform (arc length)
    backend: str  # local (process pool) | ray (tasks on the cluster at RAY_ADDRESS)
    max_retries: int  # ray: a shard whose worker dies is rerun this many times

    def check(self, name: str) -> None:
        _require(self.backend in ("local", "ray"), f"{name}.backend", "must be 'local' or 'ray'")
        _require(self.max_retries >= 0, f"{name}.max_retries", "must be >= 0")
        _require(
            self.resample in ("keep_vertices", "uniform"),
            f"{name}.resample",
            "must be 'keep_vertices' or 'uniform'",
        )
        _require(self.n_scenes >= 1, f"{name}.n_scenes", "must be >= 1")
        _require(self.shard_size >= 1, f"{name}.shard_size", "must be >= 1")
        _require(self.workers >= 0, f"{name}.workers", "must be >= 0 (0 = all cores)")
        _require(0 <= self.rrt_fraction <= 1, f"{name}.rrt_fraction", "must be in [0, 1]")
        _require(self.horizon >= 4, f"{name}.horizon", "must be >= 4 (jerk needs 4 points)")
        _require(self.rrt_range >= 0, f"{name}.rrt_range", "must be >= 0")
        _require(self.rrtstar_range >= 0, f"{name}.rrtstar_range", "must be >= 0")
        _require(0 <= self.goal_bias <= 1, f"{name}.goal_bias", "must be in [0, 1]")
        _require(self.rrt_max_iterations >= 1, f"{name}.rrt_max_iterations", "must be >= 1")
        _require(self.rrtstar_iterations >= 1, f"{name}.rrtstar_iterations", "must be >= 1")


@dataclasses.dataclass(frozen=True)
class SplitConfig:
    """``split:`` scene-disjoint train/val/test counts (paper 42,000 / 5,000 / 500)."""

    train: int
    val: int
    test: int
    seed: int

    def check(self, name: str) -> None:
        for key in ("train", "val", "test"):
            _require(getattr(self, key) >= 0, f"{name}.{key}", "must be >= 0")


@dataclasses.dataclass(frozen=True)
class JerkConfig:
    """``jerk:`` the joint-weighted jerk regularization (paper ``lossJerk``)."""

    lambda_jerk: float  # weight of L_jerk in the total loss for the `jerk` variants
    dt: float  # s between waypoints (paper: 0.04)
    time_gain: float  # w_time = 1 + time_gain * (t / (T - 4)) ** time_power
    time_power: float
    manip_gain: float  # w_manip = 1 + manip_gain * exp(-m / manip_scale)
    manip_scale: float
    joint_floor: float  # m/rad added to the Jacobian column norms before normalising
    alpha_bar_weighting: bool  # weight each sample's jerk by alpha_bar_k (x0 estimates at
    # high noise are amplified by 1/sqrt(alpha_bar_k) and carry no smoothness information)
    alpha_bar_power: float  # the weight is alpha_bar_k ** power (1 = linear in alpha_bar)
    modes: int  # jerk of the estimate's lowest sine modes (what smoothing keeps); 0 = raw

    def check(self, name: str) -> None:
        _require(self.lambda_jerk >= 0, f"{name}.lambda_jerk", "must be >= 0")
        _require(self.modes >= 0, f"{name}.modes", "must be >= 0 (0 = the raw estimate)")
        _require(self.dt > 0, f"{name}.dt", "must be > 0")
        _require(self.time_gain >= 0, f"{name}.time_gain", "must be >= 0")
        _require(self.time_power >= 0, f"{name}.time_power", "must be >= 0")
        _require(self.manip_gain >= 0, f"{name}.manip_gain", "must be >= 0")
        _require(self.manip_scale > 0, f"{name}.manip_scale", "must be > 0")
        _require(self.joint_floor >= 0, f"{name}.joint_floor", "must be >= 0")
        _require(self.alpha_bar_power >= 0, f"{name}.alpha_bar_power", "must be >= 0")


@dataclasses.dataclass(frozen=True)
class ModelConfig:
    """``model:`` the temporal U-Net and its condition encoders."""

    base_width: int
    dim_mults: tuple[int, ...]
    kernel_size: int
    groups: int  # GroupNorm groups (must divide every width)
    emb_dim: int  # timestep / condition embedding size
    obstacle_dim: int  # PointNet feature size (paper: 64)
    condition_q_goal: bool  # add the IK goal configuration to the condition (paper: false)

    def check(self, name: str) -> None:
        _require(self.base_width >= 1, f"{name}.base_width", "must be >= 1")
        _require(len(self.dim_mults) >= 1, f"{name}.dim_mults", "needs at least one level")
        _require(self.kernel_size % 2 == 1, f"{name}.kernel_size", "must be odd")
        for m in self.dim_mults:
            _require(
                (self.base_width * m) % self.groups == 0,
                f"{name}.groups",
                f"must divide every width base_width * dim_mults (got {self.base_width * m})",
            )
        _require(self.emb_dim % 2 == 0, f"{name}.emb_dim", "must be even")
        _require(self.obstacle_dim >= 1, f"{name}.obstacle_dim", "must be >= 1")


@dataclasses.dataclass(frozen=True)
class DiffusionConfig:
    """``diffusion:`` the DDPM noise schedule."""

    steps: int  # K (paper: 200)
    schedule: str  # "cosine" or "linear"
    beta_start: float  # linear schedule only
    beta_end: float
    cosine_s: float
    parameterization: str  # absolute (paper: normalized joints) | residual (from the IK line)
    inpaint_goal: bool  # last waypoint fixed to the IK goal like the start (paper: false)
    norm_eps: float  # smallest std of a normalized feature

    def check(self, name: str) -> None:
        _require(
            self.parameterization in ("absolute", "residual"),
            f"{name}.parameterization",
            "must be 'absolute' or 'residual'",
        )
        _require(self.norm_eps > 0, f"{name}.norm_eps", "must be > 0")
        _require(self.steps >= 2, f"{name}.steps", "must be >= 2")
        _require(
            self.schedule in ("cosine", "linear"), f"{name}.schedule", "must be cosine or linear"
        )
        _require(0 < self.beta_start < 1, f"{name}.beta_start", "must be in (0, 1)")
        _require(0 < self.beta_end < 1, f"{name}.beta_end", "must be in (0, 1)")
        _require(
            self.beta_start < self.beta_end,
            f"{name}.beta_start / {name}.beta_end",
            "need beta_start < beta_end",
        )


@dataclasses.dataclass(frozen=True)
class GuidanceConfig:
    """``guidance:`` constraint-guided sampling, mu~ = mu - eta_k grad C(mu)."""

    scale: float  # eta at the last (cleanest) step; 0 disables guidance
    power: float  # eta_k = scale * (1 - k / K) ** power (k = K-1 noisiest)
    max_grad_norm: float  # per-trajectory clip of grad C (normalized units); 0 = no clip
    last_steps: int  # guide only the sampler's last this many steps; -1 = every step
    metric: str  # euclidean (the paper's plain gradient) | velocity | acceleration (CHOMP)

    def check(self, name: str) -> None:
        _require(self.scale >= 0, f"{name}.scale", "must be >= 0")
        _require(
            self.metric in ("euclidean", "velocity", "acceleration"),
            f"{name}.metric",
            "must be euclidean, velocity or acceleration",
        )
        _require(
            self.last_steps == -1 or self.last_steps >= 1,
            f"{name}.last_steps",
            "must be -1 (every step) or >= 1",
        )
        _require(self.power >= 0, f"{name}.power", "must be >= 0")
        _require(self.max_grad_norm >= 0, f"{name}.max_grad_norm", "must be >= 0")


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """``train:`` optimisation of the diffusion models (the Trainer itself: ``trainer:``)."""

    seed: int
    batch_size: int
    max_epochs: int
    max_steps: int  # -1 = no step limit
    lr: float
    weight_decay: float
    grad_clip: float  # 0 = off

    def check(self, name: str) -> None:
        _require(self.batch_size >= 1, f"{name}.batch_size", "must be >= 1")
        _require(self.max_epochs >= 1, f"{name}.max_epochs", "must be >= 1")
        _require(self.max_steps == -1 or self.max_steps >= 1, f"{name}.max_steps", "-1 or >= 1")
        _require(self.lr > 0, f"{name}.lr", "must be > 0")
        _require(self.weight_decay >= 0, f"{name}.weight_decay", "must be >= 0")
        _require(self.grad_clip >= 0, f"{name}.grad_clip", "must be >= 0")


@dataclasses.dataclass(frozen=True)
class TrainerConfig:
    """``trainer:`` the Lightning ``Trainer`` of both ``train`` and ``distill``: hardware,
    distribution (DDP: ``strategy: ddp`` with ``devices`` per node x ``num_nodes``; metrics,
    checkpoints and the MLflow run are written by rank 0 only), precision, data loading."""

    accelerator: str  # "auto", "cpu", "gpu"
    devices: int  # processes (GPUs or CPU processes) per node
    num_nodes: int
    strategy: str  # "auto" (one process) | "ddp" | "ddp_spawn" | any Lightning strategy name
    precision: str  # "32-true", "bf16-mixed", ...
    num_workers: int  # data-loader worker processes per training process
    log_every_n_steps: int

    def check(self, name: str) -> None:
        _require(self.devices >= 1, f"{name}.devices", "must be >= 1")
        _require(self.num_nodes >= 1, f"{name}.num_nodes", "must be >= 1")
        _require(bool(self.strategy), f"{name}.strategy", "must name a Lightning strategy")
        _require(self.num_workers >= 0, f"{name}.num_workers", "must be >= 0")
        _require(self.log_every_n_steps >= 1, f"{name}.log_every_n_steps", "must be >= 1")


@dataclasses.dataclass(frozen=True)
class DistillConfig:
    """``distill:`` consistency distillation (paper Algorithm 1) and few-step sampling."""

    seed: int
    interval: int  # n: the teacher jumps from k + n to k
    ema_decay: float  # target theta^- <- decay * theta^- + (1 - decay) * theta
    batch_size: int
    max_epochs: int
    max_steps: int  # -1 = no step limit
    lr: float
    grad_clip: float  # 0 = off
    sample_timesteps: tuple[int, ...]  # Algorithm 2's k_1 > ... > k_M (0-based: 199 = K)

    def check(self, name: str) -> None:
        _require(self.interval >= 1, f"{name}.interval", "must be >= 1")
        _require(0 <= self.ema_decay < 1, f"{name}.ema_decay", "must be in [0, 1)")
        _require(self.batch_size >= 1, f"{name}.batch_size", "must be >= 1")
        _require(self.max_epochs >= 1, f"{name}.max_epochs", "must be >= 1")
        _require(self.max_steps == -1 or self.max_steps >= 1, f"{name}.max_steps", "-1 or >= 1")
        _require(self.lr > 0, f"{name}.lr", "must be > 0")
        _require(self.grad_clip >= 0, f"{name}.grad_clip", "must be >= 0")
        ks = self.sample_timesteps
        _require(
            len(ks) >= 1 and all(a > b for a, b in zip(ks[:-1], ks[1:])) and ks[-1] >= 0,
            f"{name}.sample_timesteps",
            f"must be strictly decreasing and >= 0 (got {list(ks)})",
        )


@dataclasses.dataclass(frozen=True)
class EvaluateConfig:
    """``evaluate:`` the paper's protocol (section IV) plus strict validity and baselines."""

    n_candidates: int  # candidates per scene per learned method (paper: 150)
    test_scenes: int  # test scenes for consistency models and baselines; -1 = all
    diffusion_scenes: int  # test scenes for the 200-step diffusion rows; -1 = all
    position_tol: float  # m (paper: 0.05)
    orientation_tol_deg: float  # deg (paper: 10)
    seed: int
    warmup: int  # untimed warm-up calls per learned method
    diffusion_warmup: int  # of the 200-step diffusion rows (0: the consistency warm-up of the
    #   same planner warms every shared part; a teacher call is ~2 min on a CPU)
    exec_jerk_candidates: int  # per scene: candidates (and strictly valid ones) timed by the
    #   time law for the jerk claim at executable timing; 0 = off
    baselines: tuple[str, ...]  # any of "ik_line", "ik_line_refined", "rrtconnect", "rrtstar"
    rrtconnect_iterations: int
    device: str  # "auto", "cpu" or "cuda"
    precision: str  # of the sampler's network: "32-true" or "bf16-mixed" (autocast)
    figures: bool
    success_at: tuple[int, ...]  # strict success also reported with only the first n candidates

    def check(self, name: str) -> None:
        _require(self.n_candidates >= 1, f"{name}.n_candidates", "must be >= 1")
        _require(
            len(self.success_at) >= 1 and all(n >= 1 for n in self.success_at),
            f"{name}.success_at",
            "must be a non-empty list of candidate counts >= 1",
        )
        _require(
            self.test_scenes == -1 or self.test_scenes >= 1,
            f"{name}.test_scenes",
            "must be -1 (all) or >= 1",
        )
        _require(
            self.diffusion_scenes == -1 or self.diffusion_scenes >= 0,
            f"{name}.diffusion_scenes",
            "must be -1 (all) or >= 0",
        )
        _require(self.position_tol > 0, f"{name}.position_tol", "must be > 0")
        _require(self.orientation_tol_deg > 0, f"{name}.orientation_tol_deg", "must be > 0")
        _require(self.warmup >= 0, f"{name}.warmup", "must be >= 0")
        _require(self.diffusion_warmup >= 0, f"{name}.diffusion_warmup", "must be >= 0")
        _require(self.exec_jerk_candidates >= 0, f"{name}.exec_jerk_candidates", "must be >= 0")
        for b in self.baselines:
            _require(
                b in ("ik_line", "ik_line_refined", "rrtconnect", "rrtstar"),
                f"{name}.baselines",
                f"entries must be ik_line, ik_line_refined, rrtconnect or rrtstar (got {b!r})",
            )
        _require(self.rrtconnect_iterations >= 1, f"{name}.rrtconnect_iterations", "must be >= 1")
        _require(
            self.device in ("auto", "cpu", "cuda"), f"{name}.device", "must be auto, cpu or cuda"
        )
        _require(
            self.precision in ("32-true", "bf16-mixed"),
            f"{name}.precision",
            "must be 32-true or bf16-mixed",
        )


@dataclasses.dataclass(frozen=True)
class SmoothingConfig:
    """``smoothing:`` low-pass projection of every sampled candidate: its deviation from
    the joint line between its own ends keeps only the lowest ``modes`` sine modes (ends
    exactly kept); 0 = off (the paper). ``in_sampler``: also project the clean estimate at
    every sampler step (guidance then acts on the smooth trajectory), not only the output."""

    modes: int
    in_sampler: bool

    def check(self, name: str) -> None:
        _require(self.modes >= 0, f"{name}.modes", "must be >= 0 (0 = off)")


@dataclasses.dataclass(frozen=True)
class RefineConfig:
    """``refine:`` trajectory optimisation of sampled candidates (DiffusionSeeder-style)."""

    enabled: bool
    candidates: int  # the lowest-cost candidates per scene that are refined; -1 = all
    iterations: int  # L-BFGS iterations on the interior waypoints
    lr: float  # L-BFGS initial step (1 = the quasi-Newton step)
    smooth_weight: float  # weight of sum ||q_{t+1} - 2 q_t + q_{t-1}||^2 (rad^2) vs C (m^2)
    jerk_weight: float  # weight of sum ||third difference of q||^2 (rad^2) vs C (m^2)
    upsample: int  # the cost is evaluated on every segment at this many sub-steps
    modes: int  # 0: every interior waypoint is free; K > 0: a correction in K sine modes

    def check(self, name: str) -> None:
        _require(
            self.candidates == -1 or self.candidates >= 1,
            f"{name}.candidates",
            "must be -1 (all) or >= 1",
        )
        _require(self.iterations >= 0, f"{name}.iterations", "must be >= 0")
        _require(self.lr > 0, f"{name}.lr", "must be > 0")
        _require(self.smooth_weight >= 0, f"{name}.smooth_weight", "must be >= 0")
        _require(self.jerk_weight >= 0, f"{name}.jerk_weight", "must be >= 0")
        _require(self.upsample >= 1, f"{name}.upsample", "must be >= 1")
        _require(self.modes >= 0, f"{name}.modes", "must be >= 0 (0 = waypoint space)")


@dataclasses.dataclass(frozen=True)
class ViewerConfig:
    """``viewer:`` the interactive 3-D viewer (``hatraj show --html``, ``reports/viewer/``)."""

    scenes: int  # test scenes evaluate writes a viewer for (all methods in each); 0 = none
    mesh_cell: float  # m: the visual meshes are simplified by vertex clustering to this cell
    capsule_segments: int  # facets around each drawn capsule

    def check(self, name: str) -> None:
        _require(self.scenes >= 0, f"{name}.scenes", "must be >= 0 (0 = no viewers)")
        _require(self.mesh_cell > 0, f"{name}.mesh_cell", "must be > 0 (m)")
        _require(self.capsule_segments >= 3, f"{name}.capsule_segments", "must be >= 3")


@dataclasses.dataclass(frozen=True)
class ExecutionConfig:
    """``execution:`` the time law that makes a planned path a motion the robot can run."""

    velocity_limits: tuple[float, ...]  # rad/s per joint (UR5 URDF)
    acceleration_limits: tuple[float, ...]  # rad/s^2 per joint
    jerk_limits: tuple[float, ...]  # rad/s^3 per joint (reported against; TOPP-RA has none)
    rate_hz: float  # controller rate the motion is sampled at (125 CB3, 500 e-Series)
    gridpoints: int  # TOPP-RA discretization points along the path
    human_speed: float  # m/s, approach speed of the human (ISO 13855 hand: 2.0)
    reaction_time: float  # s, robot reaction time T_r (ISO/TS 15066)
    stopping_time: float  # s, robot stopping time T_s
    intrusion: float  # m, intrusion distance C
    uncertainty: float  # m, position uncertainties of human and robot, Z_d + Z_r
    collaborative_speed: float  # m/s a point may always move toward the human (0 = strict SSM)
    separation: bool  # apply the speed-and-separation bound as a velocity constraint
    servoj_lookahead: float  # s, URScript servoj lookahead_time (0.03 - 0.2)
    servoj_gain: float  # URScript servoj gain (100 - 2000)
    sim_kp: float  # N m/rad, MuJoCo joint servo stiffness (simulated execution)
    sim_kv: float  # N m s/rad, its velocity feed-forward gain
    sim_timestep: float  # s, MuJoCo physics step

    def check(self, name: str) -> None:
        for key in ("velocity_limits", "acceleration_limits", "jerk_limits"):
            v = getattr(self, key)
            _require(len(v) == 6, f"{name}.{key}", "must list 6 values (one per joint)")
            _require(all(x > 0 for x in v), f"{name}.{key}", "must be > 0")
        _require(self.rate_hz > 0, f"{name}.rate_hz", "must be > 0 (Hz)")
        _require(self.gridpoints >= 2, f"{name}.gridpoints", "must be >= 2")
        for key in ("human_speed", "reaction_time", "stopping_time", "intrusion"):
            _require(getattr(self, key) >= 0, f"{name}.{key}", "must be >= 0")
        _require(self.uncertainty >= 0, f"{name}.uncertainty", "must be >= 0")
        _require(self.collaborative_speed >= 0, f"{name}.collaborative_speed", "must be >= 0")
        _require(
            0.03 <= self.servoj_lookahead <= 0.2, f"{name}.servoj_lookahead", "must be 0.03-0.2 s"
        )
        _require(100 <= self.servoj_gain <= 2000, f"{name}.servoj_gain", "must be 100-2000")
        _require(self.sim_kp > 0 and self.sim_kv >= 0, f"{name}.sim_kp", "must be > 0")
        _require(
            0 < self.sim_timestep <= 1.0 / self.rate_hz,
            f"{name}.sim_timestep",
            f"must be > 0 and at most one controller period (1 / {name}.rate_hz): lower it "
            f"or lower {name}.rate_hz",
        )


def _check_order(order: tuple[str, ...], where: str) -> None:
    """An anytime call's steps after its first batch: distinct, each a known step."""
    steps = ("more_candidates", "refine", "fallback")
    _require(
        all(st in steps for st in order) and len(set(order)) == len(order),
        where,
        f"must list distinct steps among {', '.join(steps)}",
    )


@dataclasses.dataclass(frozen=True)
class PlannerConfig:
    """``planner:`` the product's call (``Planner.plan``, ``hatraj plan``): an anytime
    search within a deadline (evaluate's method rows check every candidate instead)."""

    deadline_ms: float  # a call returns within this (+ one bounded step); 0 = no deadline
    first_candidates: int  # sampled and checked first; the rest of n only when none passes
    order: tuple[str, ...]  # steps after the first batch while none passes: more_candidates,
    #   refine, fallback (each at most once, in this order)
    fallback: str  # none | rrtconnect: OMPL inside the deadline when no candidate passes
    fallback_reserve_ms: float  # of the deadline kept for the fallback (earlier stages stop)
    fallback_modes: tuple[int, ...]  # sine modes of the fallback path's smoothed copies
    refine_patience: int  # refinement stops after this many iterations without a better cost
    refine_min_improvement: float  # relative decrease of the cost that counts as better
    threads: int  # torch CPU threads for the network; 0 = torch's default
    line_candidate: bool  # the straight joint line start -> IK goal joins the first batch
    escape_steps: tuple[float, ...]  # rad: straight moves tried out of a start in the margin
    escape_directions: int  # random directions tried at each step (after the cost gradient)

    def check(self, name: str) -> None:
        _require(self.deadline_ms >= 0, f"{name}.deadline_ms", "must be >= 0 (0 = none)")
        _require(self.first_candidates >= 1, f"{name}.first_candidates", "must be >= 1")
        _check_order(self.order, f"{name}.order")
        _require(
            self.fallback in ("none", "rrtconnect"),
            f"{name}.fallback",
            "must be 'none' or 'rrtconnect'",
        )
        _require(self.fallback_reserve_ms >= 0, f"{name}.fallback_reserve_ms", "must be >= 0")
        _require(
            all(m >= 1 for m in self.fallback_modes),
            f"{name}.fallback_modes",
            "must list sine-mode counts >= 1 ([] = the shortcut path only)",
        )
        _require(
            len(self.escape_steps) >= 1 and all(0 < x <= math.pi for x in self.escape_steps),
            f"{name}.escape_steps",
            "must list joint moves in (0, pi] rad",
        )
        _require(self.escape_directions >= 0, f"{name}.escape_directions", "must be >= 0")
        _require(self.refine_patience >= 1, f"{name}.refine_patience", "must be >= 1")
        _require(
            0 <= self.refine_min_improvement < 1,
            f"{name}.refine_min_improvement",
            "must be in [0, 1)",
        )
        _require(self.threads >= 0, f"{name}.threads", "must be >= 0 (0 = torch's default)")


@dataclasses.dataclass(frozen=True)
class MovingConfig:
    """``moving:`` moving humans (``hatraj scenes --moving``, the ``follow`` stage): the
    torso fixed, the arm reaching from a rest posture to the handover posture of ``scene:``
    along a straight minimum-jerk hand path (metres, degrees, seconds)."""

    rest_shoulder_flexion_deg: tuple[float, float]  # the rest posture before the reach
    rest_shoulder_abduction_deg: tuple[float, float]
    rest_elbow_flexion_deg: tuple[float, float]
    peak_hand_speed: tuple[float, float]  # m/s; minimum jerk: peak = 1.875 L / duration
    onset_s: tuple[float, float]  # s the human holds the rest posture before reaching
    keyframes: int  # keyframes of the reach (the onset adds one)
    arm_fit_tol: float  # m: a keyframe whose arm cannot put the hand on the line is redrawn
    max_tries: int  # draws per moving scene before giving up

    def check(self, name: str) -> None:
        for key in (
            "rest_shoulder_flexion_deg",
            "rest_shoulder_abduction_deg",
            "rest_elbow_flexion_deg",
            "onset_s",
        ):
            _range(getattr(self, key), f"{name}.{key}", lo=0.0)
        _range(self.peak_hand_speed, f"{name}.peak_hand_speed", lo=1e-3)
        _require(self.keyframes >= 2, f"{name}.keyframes", "must be >= 2")
        _require(self.arm_fit_tol > 0, f"{name}.arm_fit_tol", "must be > 0 (m)")
        _require(self.max_tries >= 1, f"{name}.max_tries", "must be >= 1")


@dataclasses.dataclass(frozen=True)
class FollowConfig:
    """``follow:`` closed-loop replanning for a moving human (``Planner.replan``,
    ``hatraj follow``, the ``follow`` stage)."""

    rate_hz: float  # replans per second; each new motion takes over one period later
    deadline_ms: float  # each replan's planner deadline
    rest_deadline_ms: float  # at rest with no plan, the deadline doubles per missed cycle to this
    first_candidates: int  # sampled in a replan when the warm start does not pass
    order: tuple[str, ...]  # a replan's steps while none passes (as planner.order)
    fallback_reserve_ms: float  # of the replan deadline kept for the fallback
    prediction_horizon_s: float  # the human's capsules swept at constant velocity over this
    prediction_samples: int  # capsule copies along the sweep (>= 2: now and the horizon)
    warm_timestep: int  # the previous plan noised to this timestep, one consistency step
    warm_candidates: int  # such candidates per replan (0: the shifted plan alone)
    blend_s: tuple[float, ...]  # cross-fade lengths tried, shortest first (C2 junction)
    brake_s: tuple[float, ...]  # stop along the executing path: durations tried
    keep_tolerance_m: float  # the previous plan is kept while it ends this close to the goal
    keep_tolerance_deg: float
    settle_s: float  # simulated after the human's last keyframe (the time budget)
    n_scenes: int  # moving scenes of the follow stage
    seed: int  # their draw (disjoint from generate.seed's scenes)

    def check(self, name: str) -> None:
        _require(self.rate_hz > 0, f"{name}.rate_hz", "must be > 0 (Hz)")
        _require(self.deadline_ms > 0, f"{name}.deadline_ms", "must be > 0 (ms)")
        _require(
            self.rest_deadline_ms >= self.deadline_ms,
            f"{name}.rest_deadline_ms",
            f"must be >= {name}.deadline_ms (ms; equal: no growth)",
        )
        _require(self.first_candidates >= 1, f"{name}.first_candidates", "must be >= 1")
        _check_order(self.order, f"{name}.order")
        _require(self.fallback_reserve_ms >= 0, f"{name}.fallback_reserve_ms", "must be >= 0")
        _require(self.prediction_horizon_s >= 0, f"{name}.prediction_horizon_s", "must be >= 0")
        _require(self.prediction_samples >= 2, f"{name}.prediction_samples", "must be >= 2")
        _require(self.warm_timestep >= 0, f"{name}.warm_timestep", "must be >= 0")
        _require(self.warm_candidates >= 0, f"{name}.warm_candidates", "must be >= 0")
        for key in ("blend_s", "brake_s"):
            v = getattr(self, key)
            _require(
                len(v) >= 1 and all(x > 0 for x in v) and list(v) == sorted(v),
                f"{name}.{key}",
                "must list increasing durations > 0 (s)",
            )
        _require(self.keep_tolerance_m > 0, f"{name}.keep_tolerance_m", "must be > 0 (m)")
        _require(self.keep_tolerance_deg > 0, f"{name}.keep_tolerance_deg", "must be > 0")
        _require(self.settle_s > 0, f"{name}.settle_s", "must be > 0 (s)")
        _require(self.n_scenes >= 1, f"{name}.n_scenes", "must be >= 1")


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
    evaluate: EvaluateConfig
    viewer: ViewerConfig
    execution: ExecutionConfig
    planner: PlannerConfig
    moving: MovingConfig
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
