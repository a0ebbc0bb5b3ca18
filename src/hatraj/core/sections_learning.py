"""The typed sections of the models and their training: ``jerk``, ``model``,
``diffusion``, ``guidance`` (and ``consistency_guidance``), ``train``, ``trainer``,
``distill``."""

from __future__ import annotations

import dataclasses

from hatraj.core.typed import _require

__all__ = [
    "DiffusionConfig",
    "DistillConfig",
    "GuidanceConfig",
    "JerkConfig",
    "ModelConfig",
    "TrainConfig",
    "TrainerConfig",
]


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
        _require(self.groups >= 1, f"{name}.groups", "must be >= 1 (GroupNorm groups)")
        for m in self.dim_mults:
            _require(
                (self.base_width * m) % self.groups == 0,
                f"{name}.groups",
                f"must divide every width {name}.base_width * {name}.dim_mults (got "
                f"{self.base_width * m})",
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
