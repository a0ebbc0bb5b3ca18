"""Loss terms: small named functions returning ``(loss, info)``.

Shapes: trajectories ``[batch, horizon, 6]``; joint trajectories in rad.
"""

from __future__ import annotations

import torch

from hatraj.core.config import JerkConfig
from hatraj.robot.kinematics import ee_jacobian, forward_kinematics, manipulability
from hatraj.robot.ur5 import KinematicChain

__all__ = ["diffusion_mse_loss", "jerk_loss", "jerk_weights", "third_difference"]

Info = dict[str, float]


def diffusion_mse_loss(
    eps: torch.Tensor, eps_hat: torch.Tensor, fixed_start: bool = True, fixed_goal: bool = False
) -> tuple[torch.Tensor, Info]:
    """The paper's ``diffusionMSE`` ||eps - eps_hat||^2, averaged; waypoint 0 (always q_start,
    imposed rather than denoised) is excluded when ``fixed_start``, the last waypoint (the
    inpainted IK goal) when ``fixed_goal``."""
    err = (eps - eps_hat) ** 2
    if fixed_start:
        err = err[:, 1:]
    if fixed_goal:
        err = err[:, :-1]
    loss = err.mean()
    return loss, {"loss_mse": float(loss.detach())}


def third_difference(q: torch.Tensor) -> torch.Tensor:
    """``Δ³q_t = q_{t+3} - 3 q_{t+2} + 3 q_{t+1} - q_t``: ``[B, T, n] -> [B, T-3, n]``."""
    if q.ndim != 3 or q.shape[1] < 4:
        raise ValueError(f"need [batch, horizon >= 4, dof], got {tuple(q.shape)}")
    return q[:, 3:] - 3 * q[:, 2:-1] + 3 * q[:, 1:-2] - q[:, :-3]


@torch.no_grad()
def jerk_weights(
    chain: KinematicChain, q: torch.Tensor, cfg: JerkConfig
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The three weights of the paper's ``lossJerk``, computed without gradient at the
    middle of each jerk window, ``qbar_t = (q_{t+1} + q_{t+2}) / 2``:

    - ``w_time [T-3]  = 1 + time_gain * (t / (T - 4)) ** time_power`` (grows toward T-1);
    - ``w_manip [B, T-3] = 1 + manip_gain * exp(-m(qbar_t) / manip_scale)`` with
      m = sqrt(det(J J^T)) (larger at low manipulability);
    - ``w_joint [B, T-3, 6] = (|J_v[:, j]| + joint_floor) / mean_j(|J_v[:, j]| + joint_floor)``,
      the column norms of the translational Jacobian (m/rad), normalised to mean 1 per
      waypoint (``joint_floor`` keeps a joint on the EE axis from weight 0).
    """
    qbar = 0.5 * (q[:, 1:-2] + q[:, 2:-1])
    n = qbar.shape[1]
    t = torch.arange(n, device=q.device, dtype=q.dtype)
    w_time = 1 + cfg.time_gain * (t / max(n - 1, 1)) ** cfg.time_power
    fk = forward_kinematics(chain, qbar)
    J = ee_jacobian(chain, qbar, fk)
    w_manip = 1 + cfg.manip_gain * torch.exp(-manipulability(J) / cfg.manip_scale)
    col = J[..., :3, :].norm(dim=-2) + cfg.joint_floor
    w_joint = col / col.mean(-1, keepdim=True)
    return w_time, w_manip, w_joint


def jerk_loss(
    chain: KinematicChain,
    q: torch.Tensor,
    cfg: JerkConfig,
    sample_weight: torch.Tensor | None = None,
) -> tuple[torch.Tensor, Info]:
    """The paper's ``lossJerk``: ``E_t[w_time w_manip ||Δ³q_t / Δt³||²_{W_joint}]`` in
    rad²/s⁶ on a clean trajectory estimate ``q [B, T, 6]`` (rad), Δt = ``jerk.dt``;
    ``sample_weight [B]`` (e.g. alpha_bar_k) scales each trajectory's term."""
    jerk = third_difference(q) / cfg.dt**3
    w_time, w_manip, w_joint = jerk_weights(chain, q.detach(), cfg)
    per_t = (w_joint * jerk**2).sum(-1)  # weighted squared norm [B, T-3]
    per_sample = (w_time * w_manip * per_t).mean(-1)
    if sample_weight is not None:
        per_sample = per_sample * sample_weight
    loss = per_sample.mean()
    return loss, {
        "loss_jerk": float(loss.detach()),
        "jerk_ms": float((jerk.detach() ** 2).sum(-1).mean()),
    }
