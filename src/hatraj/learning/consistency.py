"""Consistency distillation (the paper's Algorithm 1) as a LightningModule.

Holds a frozen teacher (a trained :class:`~hatraj.learning.ddpm.DiffusionModel` network), a student
initialised from it, and an explicit EMA target copy of the student used inside the loss and
updated after every optimizer step. Loss: ``consistencyTotLoss`` = ``lossCD`` (weighted by
alpha_bar_{k+n}) + ``lambda_jerk * lossJerk`` on the student's clean estimate.
Sampling: Algorithm 2 (:func:`hatraj.sampling.sample` with this module: the student).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import lightning as L
import torch
from torch import nn

from hatraj.core.config import (
    DiffusionConfig,
    DistillConfig,
    JerkConfig,
    from_params,
)
from hatraj.learning.condition import Condition
from hatraj.learning.datamodule import FeatureNormalizer
from hatraj.learning.ddpm import (
    LossLoggingMixin,
    conditioned_eps,
    impose_ends,
    jerk_term,
    load_checkpoint_module,
    schedule_from_params,
    stored_section,
)
from hatraj.learning.diffusion import add_noise, predict_x0, renoise
from hatraj.robot.ur5 import KinematicChain

__all__ = ["ConsistencyModel", "consistency_distillation_loss", "ema_update"]


@torch.no_grad()
def ema_update(target: nn.Module, online: nn.Module, decay: float) -> None:
    """theta^- <- decay * theta^- + (1 - decay) * theta (parameters and buffers)."""
    for t, s in zip(target.parameters(), online.parameters()):
        t.mul_(decay).add_(s.detach(), alpha=1 - decay)
    for t, s in zip(target.buffers(), online.buffers()):
        t.copy_(s)


class ConsistencyModel(LossLoggingMixin, L.LightningModule):
    """Student ``f_theta``, EMA target ``f_theta^-`` and frozen teacher ``eps_Phi``."""

    def __init__(
        self,
        teacher: nn.Module,
        normalizer: FeatureNormalizer,
        chain: KinematicChain,
        hparams: Mapping[str, Any],
    ) -> None:
        super().__init__()
        self.save_hyperparameters(dict(hparams))
        hp = self.hparams
        self.teacher = teacher
        self.teacher.requires_grad_(False)
        self.teacher.eval()
        self.student = copy.deepcopy(teacher).requires_grad_(True).train()
        self.target = copy.deepcopy(teacher).requires_grad_(False).eval()
        self.normalizer = normalizer
        self.chain = chain
        self.cfg = from_params(DistillConfig, hp["distill"], "distill")
        self.jerk_cfg = from_params(JerkConfig, stored_section(hp, "jerk"), "jerk")
        self.lambda_jerk = float(hp["lambda_jerk"])
        self.horizon = int(hp["horizon"])
        diffusion_cfg = from_params(DiffusionConfig, hp["diffusion"], "diffusion")
        self.sched = schedule_from_params(diffusion_cfg)
        self.inpaint_goal = diffusion_cfg.inpaint_goal
        if self.cfg.interval >= self.sched.steps:
            raise ValueError(
                f"distill.interval={self.cfg.interval} must be < "
                f"diffusion.steps={self.sched.steps}"
            )

    def train(self, mode: bool = True) -> ConsistencyModel:
        super().train(mode)
        self.teacher.eval()  # frozen, always in eval mode
        return self

    def _eps(self, net: nn.Module, x: torch.Tensor, k: torch.Tensor, cond: Condition):
        return conditioned_eps(net, self.normalizer, x, k, cond)

    def predict_eps(self, x: torch.Tensor, k: torch.Tensor, cond: Condition) -> torch.Tensor:
        """The student's noise prediction ``eps_theta^C`` (used by the sampler)."""
        return self._eps(self.student, x, k, cond)

    def loss(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        return consistency_distillation_loss(self, batch)

    def on_train_batch_end(self, outputs: Any, batch: Any, batch_idx: int) -> None:
        ema_update(self.target, self.student, self.cfg.ema_decay)

    def configure_optimizers(self) -> torch.optim.Optimizer:
        return torch.optim.Adam(self.student.parameters(), lr=self.cfg.lr)

    @classmethod
    def from_checkpoint(cls, path: str | Path, map_location: str | torch.device = "cpu"):
        """Rebuild the three networks from the checkpoint's hparams and load them."""
        return load_checkpoint_module(cls, path, "distill", map_location)


def consistency_distillation_loss(
    m: ConsistencyModel, batch: dict[str, torch.Tensor]
) -> tuple[torch.Tensor, dict[str, float]]:
    """Algorithm 1 on one batch; returns ``(consistencyTotLoss, info)``.

    k ~ U{0 .. K-1-n}; q^{k+n} by ``noiseInjectionEqu``; teacher eps at k+n -> teacher clean
    estimate (``consistencyFunction``) -> ``teacherGuidedState`` q^{k,Phi} (re-noised with the
    teacher's eps); target estimate f_theta^-(q^{k,Phi}, k) (no grad); student estimate
    f_theta(q^{k+n}, k+n); ``lossCD`` = E[alpha_bar_{k+n} ||f_theta - f_theta^-||^2]."""
    cond = Condition.from_batch(batch)
    sched = m.sched
    n = m.cfg.interval
    x0 = m.normalizer.encode(batch["trajectory"], cond.q_start, cond.q_goal)
    B = x0.shape[0]
    k = torch.randint(0, sched.steps - n, (B,), device=x0.device)
    kn = k + n
    eps = torch.randn_like(x0)
    ends = m.inpaint_goal
    x_kn = impose_ends(add_noise(sched, x0, kn, eps), x0, ends)
    with torch.no_grad():
        eps_t = m._eps(m.teacher, x_kn, kn, cond)
        x0_teacher = predict_x0(sched, x_kn, kn, eps_t)
        q_k = impose_ends(renoise(sched, x0_teacher, k, eps_t), x0, ends)
        f_target = predict_x0(sched, q_k, k, m._eps(m.target, q_k, k, cond))
        f_target = impose_ends(f_target, x0, ends)
    f_student = predict_x0(sched, x_kn, kn, m._eps(m.student, x_kn, kn, cond))
    f_student = impose_ends(f_student, x0, ends)
    w = sched.alpha_bar.to(x0)[kn]
    cd = (w * ((f_student - f_target) ** 2).flatten(1).mean(1)).mean()
    info = {"loss_cd": float(cd.detach())}
    loss = cd + jerk_term(m, f_student, kn, cond, info)
    info["loss"] = float(loss.detach())
    return loss, info
