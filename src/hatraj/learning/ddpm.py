"""The diffusion planner as a LightningModule (network, normalizer and schedule injected).

Training (paper section II-B/C): noise the normalized clean trajectory (``noiseInjectionEqu``)
with waypoint 0 kept at q_start, predict eps, loss ``diffusionTotLoss`` = ``diffusionMSE`` +
``lambda_jerk * lossJerk`` on the clean estimate (``consistencyFunction``) in rad.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import lightning as L
import torch
from torch import nn

from hatraj.core.config import (
    DiffusionConfig,
    JerkConfig,
    ModelConfig,
    RobotConfig,
    TrainConfig,
    from_params,
)
from hatraj.learning.condition import Condition
from hatraj.learning.datamodule import FeatureNormalizer
from hatraj.learning.diffusion import NoiseSchedule, add_noise, make_schedule, predict_x0
from hatraj.learning.losses import diffusion_mse_loss, jerk_loss
from hatraj.learning.sine_modes import smoothing_projection
from hatraj.learning.unet import TemporalUNet
from hatraj.robot.ur5 import KinematicChain

__all__ = [
    "DiffusionModel",
    "LossLoggingMixin",
    "build_unet",
    "conditioned_eps",
    "eval_mode",
    "impose_ends",
    "jerk_term",
    "load_checkpoint_module",
    "safe_load_checkpoint",
    "schedule_from_params",
    "stored_params",
    "stored_section",
]


def build_unet(cfg: ModelConfig, horizon: int) -> TemporalUNet:
    return TemporalUNet(
        dof=6,
        horizon=horizon,
        base_width=cfg.base_width,
        dim_mults=cfg.dim_mults,
        kernel_size=cfg.kernel_size,
        groups=cfg.groups,
        emb_dim=cfg.emb_dim,
        obstacle_dim=cfg.obstacle_dim,
        condition_q_goal=cfg.condition_q_goal,
    )


def schedule_from_params(cfg: DiffusionConfig) -> NoiseSchedule:
    return make_schedule(cfg.schedule, cfg.steps, cfg.beta_start, cfg.beta_end, cfg.cosine_s)


@contextlib.contextmanager
def eval_mode(module: nn.Module) -> Iterator[None]:
    """Evaluation mode for the duration of the block, then the previous mode (nothing to
    switch, and no cost, when the module is in evaluation mode already: ``eval()`` and
    ``train()`` set every submodule)."""
    if not module.training:
        yield
        return
    was = module.training
    module.eval()
    try:
        yield
    finally:
        module.train(was)


def load_checkpoint_module(cls, path: str | Path, stage: str, map_location: Any = "cpu"):
    """Rebuild a hatraj LightningModule (a U-Net from the checkpoint's ``model`` hparams,
    a normalizer, the robot chain) and load its weights. ``stage`` names the DVC stage that
    makes the file (for the error message)."""
    from hatraj.robot.factory import make_robot

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: checkpoint not found (run `dvc repro {stage}`)")
    ckpt = safe_load_checkpoint(path, map_location)
    hp = ckpt["hyper_parameters"]
    robot = make_robot(from_params(RobotConfig, hp["robot"], "robot"))
    check_checkpoint_fits(hp, robot.digest, path)
    net = build_unet(from_params(ModelConfig, hp["model"], "model"), int(hp["horizon"]))
    model = cls(net, FeatureNormalizer(), robot.chain, hp)
    model.load_state_dict(ckpt["state_dict"])
    model.eval()
    return model


# bump when a checkpoint written before cannot be read correctly (2: the trainer: section
# split off train: and distill:)
CHECKPOINT_FORMAT = 2


def check_checkpoint_fits(hp: Mapping[str, Any], robot_digest: str, path: str | Path) -> None:
    """Refuse a checkpoint written for another checkpoint format or another robot model
    (``hp["checkpoint_format"]``, ``hp["robot_digest"]`` vs :attr:`hatraj.robot.ur5.UR5.digest`
    of the robot it names), with the fix in the message. Checkpoints from before these
    keys existed are format 1 and carry no digest."""
    fmt = hp.get("checkpoint_format", 1)
    if fmt != CHECKPOINT_FORMAT:
        raise ValueError(
            f"{path}: checkpoint format {fmt}, this hatraj reads format {CHECKPOINT_FORMAT}: "
            "retrain it (`dvc repro train distill`) or use the hatraj version that wrote it"
        )
    stored = hp.get("robot_digest")
    if stored is not None and stored != robot_digest:
        raise ValueError(
            f"{path}: trained for another robot model (URDF/SRDF or robot: section digest "
            f"{stored}, installed {robot_digest}): retrain it on this robot "
            "(`dvc repro train distill`) or install the example-robot-data that it used"
        )


# Keys added to a stored params section after checkpoint format 2 was fixed, each with the
# value that every checkpoint written before the key existed was trained with.
_ADDED_KEYS: dict[str, dict[str, Any]] = {
    # fit_cuts hard-coded before 2026-12-15; margin_slack (a verdict setting, not a trained
    # one) added 2026-12-17 with the one mesh verdict
    "collision": {"fit_cuts": [0.2, 0.35, 0.5, 0.65, 0.8], "margin_slack": 0.0005},
    # linear alpha_bar weighting before 2026-12-15, the raw estimate's jerk before 2026-12-16
    "jerk": {"alpha_bar_power": 1.0, "modes": 0},
    # the draw and search boxes were the joint limits [-pi, pi] before 2026-12-22, when the
    # verdict's limits became the URDF's
    "scene": {"start_range_deg": 180.0},
    "generate": {"search_range_deg": 180.0},
    "planner": {"goal_turns": False, "fallback_range": 0.0, "turned_goal": "none"},
}


# Keys removed from a section since checkpoint format 2: dropped from a stored section.
_REMOVED_KEYS: dict[str, tuple[str, ...]] = {
    # the near-miss band of the capsule verdict, 2026-12-17: every capsule failure is now
    # re-decided on the meshes (one verdict for every stage)
    "collision": ("exact_band",),
    # planner settings tried and removed the same day, 2026-12-22 (first batch from the way
    # out of a margin start; the fallback's straight exits: the same scenes planned);
    # checkpoints of that day may carry them
    "planner": ("escape_first_batch", "exit_steps", "exit_below"),
}


def stored_section(hp: Mapping[str, Any], name: str) -> dict[str, Any]:
    """Section ``name`` of a checkpoint's stored params, keys added since it was written
    filled with the value it was trained with and keys removed since dropped (so a
    format-2 checkpoint stays loadable)."""
    out = {**_ADDED_KEYS.get(name, {}), **dict(hp[name])}
    for k in _REMOVED_KEYS.get(name, ()):
        out.pop(k, None)
    return out


def stored_params(hp: Mapping[str, Any]) -> dict[str, Any] | None:
    """Every params section a checkpoint stores (``hp["params"]``, written by ``train`` and
    ``distill`` since 2026-12-17), each through :func:`stored_section`; None for an older
    checkpoint, which carries only its model's sections."""
    if not isinstance(hp.get("params"), Mapping):
        return None
    full = hp["params"]
    return {n: stored_section(full, n) if isinstance(full[n], Mapping) else full[n] for n in full}


def safe_load_checkpoint(path: str | Path, map_location: Any = "cpu") -> dict[str, Any]:
    """``torch.load`` with ``weights_only=True`` (tensors and plain containers only: a
    crafted pickle cannot run code); anything else is refused with a clear error."""
    try:
        ckpt = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as exc:
        raise ValueError(
            f"{path}: not a safe hatraj checkpoint (it holds objects other than tensors and "
            f"plain data, or is not a checkpoint at all: {str(exc).splitlines()[0][:200]})"
        ) from exc
    if not isinstance(ckpt, dict) or "hyper_parameters" not in ckpt or "state_dict" not in ckpt:
        raise ValueError(f"{path}: not a safe hatraj checkpoint (no hyper_parameters)")
    return ckpt


def conditioned_eps(
    net: nn.Module, nz: FeatureNormalizer, x: torch.Tensor, k: torch.Tensor, cond: Condition
) -> torch.Tensor:
    """``net``'s noise prediction for normalized ``x [B, T, 6]`` at ``k [B]`` under the raw
    condition ``cond`` (normalized here)."""
    return net(
        x,
        k,
        nz.joints(cond.q_start),
        nz.goal(cond.goal_pose9),
        nz.capsules(cond.capsules, cond.capsule_mask),
        cond.capsule_mask,
        nz.joints(cond.q_goal),
    )


def impose_ends(x: torch.Tensor, x0: torch.Tensor, inpaint_goal: bool) -> torch.Tensor:
    """``x [B, T, 6]`` with waypoint 0 (q_start, never noised) and, with ``inpaint_goal``,
    the last waypoint (q_goal) taken from the clean ``x0`` (not in place)."""
    x = torch.cat([x0[:, :1], x[:, 1:]], dim=1)
    if inpaint_goal:
        x = torch.cat([x[:, :-1], x0[:, -1:]], dim=1)
    return x


def jerk_term(
    module: L.LightningModule,
    x0_hat: torch.Tensor,
    k: torch.Tensor,
    cond: Condition,
    info: dict[str, float],
) -> torch.Tensor:
    """``lambda_jerk * lossJerk`` on a network-space clean estimate ``x0_hat [B, T, 6]``
    noised at ``k [B]`` under ``cond`` (weighted by alpha_bar_k ** ``jerk.alpha_bar_power``
    if ``jerk.alpha_bar_weighting``), measured on the estimate's lowest ``jerk.modes`` sine
    modes when > 0 (:func:`hatraj.sampling.smoothing_projection`: the part of it that the
    planner's smoothing keeps). The jerk is always measured into ``info`` (both variants log
    it); it carries gradient only if lambda > 0."""
    lam = module.lambda_jerk
    with torch.set_grad_enabled(torch.is_grad_enabled() and lam > 0):
        cfg = module.jerk_cfg
        ab = module.sched.alpha_bar.to(x0_hat)[k]
        w = ab**cfg.alpha_bar_power if cfg.alpha_bar_weighting else None
        q = module.normalizer.decode(x0_hat, cond.q_start, cond.q_goal)
        q = smoothing_projection(q, cfg.modes)
        jl, jinfo = jerk_loss(module.chain, q, cfg, w)
    info.update(jinfo)
    return lam * jl if lam > 0 else x0_hat.new_zeros(())


class LossLoggingMixin:
    """``training_step`` / ``validation_step`` that log every ``info`` entry of
    ``self.loss(batch)`` per epoch as ``train/<name>`` / ``val/<name>``."""

    def _logged_loss(self, batch: dict[str, torch.Tensor], prefix: str) -> torch.Tensor:
        loss, info = self.loss(batch)
        self.log_dict(
            {f"{prefix}/{k}": v for k, v in info.items()},
            on_step=False,
            on_epoch=True,
            batch_size=batch["trajectory"].shape[0],
        )
        return loss

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        return self._logged_loss(batch, "train")

    def validation_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        self._logged_loss(batch, "val")


class DiffusionModel(LossLoggingMixin, L.LightningModule):
    """eps-prediction DDPM over ``[batch, horizon, 6]`` trajectories.

    ``hparams`` (saved in the checkpoint) holds the params sections needed to rebuild it:
    model, diffusion, jerk, train, robot, collision, plus ``horizon`` and ``lambda_jerk``."""

    def __init__(
        self,
        net: nn.Module,
        normalizer: FeatureNormalizer,
        chain: KinematicChain,
        hparams: Mapping[str, Any],
    ) -> None:
        super().__init__()
        self.net = net
        self.normalizer = normalizer
        self.chain = chain
        self.save_hyperparameters(dict(hparams))
        hp = self.hparams
        self.diffusion_cfg = from_params(DiffusionConfig, hp["diffusion"], "diffusion")
        self.jerk_cfg = from_params(JerkConfig, stored_section(hp, "jerk"), "jerk")
        self.train_cfg = from_params(TrainConfig, hp["train"], "train")
        self.lambda_jerk = float(hp["lambda_jerk"])
        self.horizon = int(hp["horizon"])
        self.sched = schedule_from_params(self.diffusion_cfg)
        self.inpaint_goal = self.diffusion_cfg.inpaint_goal

    # ---- model ---------------------------------------------------------------------------
    def predict_eps(self, x: torch.Tensor, k: torch.Tensor, cond: Condition) -> torch.Tensor:
        """eps_hat for normalized ``x [B, T, 6]`` at timesteps ``k [B]`` under raw ``cond``."""
        return conditioned_eps(self.net, self.normalizer, x, k, cond)

    def loss(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        """``diffusionTotLoss`` on one batch; returns ``(loss, info)``."""
        cond = Condition.from_batch(batch)
        x0 = self.normalizer.encode(batch["trajectory"], cond.q_start, cond.q_goal)
        B = x0.shape[0]
        k = torch.randint(0, self.sched.steps, (B,), device=x0.device)
        eps = torch.randn_like(x0)
        xk = impose_ends(add_noise(self.sched, x0, k, eps), x0, self.inpaint_goal)
        eps_hat = self.predict_eps(xk, k, cond)
        loss, info = diffusion_mse_loss(eps, eps_hat, fixed_goal=self.inpaint_goal)
        x0_hat = impose_ends(predict_x0(self.sched, xk, k, eps_hat), x0, self.inpaint_goal)
        loss = loss + jerk_term(self, x0_hat, k, cond, info)
        info["loss"] = float(loss.detach())
        return loss, info

    def configure_optimizers(self) -> torch.optim.Optimizer:
        return torch.optim.AdamW(
            self.net.parameters(), lr=self.train_cfg.lr, weight_decay=self.train_cfg.weight_decay
        )

    # ---- persistence ---------------------------------------------------------------------
    @classmethod
    def from_checkpoint(cls, path: str | Path, map_location: str | torch.device = "cpu"):
        """Rebuild network, normalizer and chain from the checkpoint's hparams and load it."""
        return load_checkpoint_module(cls, path, "train", map_location)
