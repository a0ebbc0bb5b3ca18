"""Conditional temporal U-Net (Janner et al. 2022) with a PointNet-style obstacle encoder.

``TemporalUNet(x [B, T, dof], k [B], q_start [B, dof], goal9 [B, 9], obstacles [B, N, 7],
mask [B, N]) -> eps_hat [B, T, dof]``. All condition features are expected normalized.
"""

from __future__ import annotations

import math

import torch
from torch import nn

__all__ = ["ObstacleEncoder", "ResidualTemporalBlock", "TemporalUNet", "sinusoidal_embedding"]


def sinusoidal_embedding(k: torch.Tensor, dim: int) -> torch.Tensor:
    """Sinusoidal timestep embedding ``[B] -> [B, dim]``."""
    half = dim // 2
    freq = torch.exp(-math.log(10000.0) * torch.arange(half, device=k.device) / max(half - 1, 1))
    arg = k.float()[:, None] * freq[None]
    return torch.cat([arg.sin(), arg.cos()], dim=-1)


class ObstacleEncoder(nn.Module):
    """Shared 2-layer MLP with Mish (7 -> hidden -> out) per capsule, masked max-pool.

    Permutation invariant over the obstacle axis; padded capsules (mask False) are ignored;
    a scene with no obstacle encodes to zeros."""

    def __init__(self, in_dim: int = 7, hidden: int = 64, out_dim: int = 64) -> None:
        super().__init__()
        self.out_dim = out_dim
        self.mlp = nn.Sequential(nn.Linear(in_dim, hidden), nn.Mish(), nn.Linear(hidden, out_dim))

    def forward(self, obstacles: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        if obstacles.ndim != 3 or obstacles.shape[-1] != 7:
            raise ValueError(f"obstacles must be [B, N, 7], got {tuple(obstacles.shape)}")
        if obstacles.shape[1] == 0:
            return obstacles.new_zeros(obstacles.shape[0], self.out_dim)
        f = self.mlp(obstacles)
        f = f.masked_fill(~mask[..., None], float("-inf"))
        pooled = f.max(dim=1).values
        return torch.where(torch.isfinite(pooled), pooled, torch.zeros_like(pooled))


class ResidualTemporalBlock(nn.Module):
    """Two (Conv1d + GroupNorm + Mish) layers over the waypoint axis, the embedding added
    between them, and a 1x1 residual connection. ``x [B, C_in, T], emb [B, E]``."""

    def __init__(self, c_in: int, c_out: int, emb_dim: int, kernel: int, groups: int) -> None:
        super().__init__()
        pad = kernel // 2
        self.conv1 = nn.Sequential(
            nn.Conv1d(c_in, c_out, kernel, padding=pad), nn.GroupNorm(groups, c_out), nn.Mish()
        )
        self.conv2 = nn.Sequential(
            nn.Conv1d(c_out, c_out, kernel, padding=pad), nn.GroupNorm(groups, c_out), nn.Mish()
        )
        self.emb = nn.Sequential(nn.Mish(), nn.Linear(emb_dim, c_out))
        self.res = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def forward(self, x: torch.Tensor, emb: torch.Tensor) -> torch.Tensor:
        h = self.conv1(x) + self.emb(emb)[..., None]
        return self.conv2(h) + self.res(x)


class TemporalUNet(nn.Module):
    """The denoiser ``eps_theta(q^k, k, c)`` of the paper (also the consistency backbone)."""

    def __init__(
        self,
        dof: int,
        horizon: int,
        base_width: int,
        dim_mults: tuple[int, ...],
        kernel_size: int,
        groups: int,
        emb_dim: int,
        obstacle_dim: int,
        goal_dim: int = 9,
        condition_q_goal: bool = False,
    ) -> None:
        super().__init__()
        levels = len(dim_mults)
        if horizon % (2 ** (levels - 1)) != 0:
            raise ValueError(
                f"horizon {horizon} must be divisible by 2^(len(model.dim_mults) - 1) = "
                f"{2 ** (levels - 1)}"
            )
        self.dof, self.horizon, self.emb_dim = dof, horizon, emb_dim
        self.condition_q_goal = condition_q_goal
        self.obstacles = ObstacleEncoder(7, obstacle_dim, obstacle_dim)
        self.cond = nn.Sequential(
            nn.Linear(dof * (2 if condition_q_goal else 1) + goal_dim + obstacle_dim, emb_dim * 2),
            nn.Mish(),
            nn.Linear(emb_dim * 2, emb_dim),
        )
        self.time = nn.Sequential(
            nn.Linear(emb_dim, emb_dim * 2), nn.Mish(), nn.Linear(emb_dim * 2, emb_dim)
        )
        widths = [base_width * m for m in dim_mults]
        self.inp = nn.Conv1d(dof, widths[0], 1)
        self.down = nn.ModuleList()
        c = widths[0]
        for i, w in enumerate(widths):
            last = i == levels - 1
            self.down.append(
                nn.ModuleList(
                    [
                        ResidualTemporalBlock(c, w, emb_dim, kernel_size, groups),
                        ResidualTemporalBlock(w, w, emb_dim, kernel_size, groups),
                        nn.Conv1d(w, w, 3, stride=2, padding=1) if not last else nn.Identity(),
                    ]
                )
            )
            c = w
        self.mid1 = ResidualTemporalBlock(c, c, emb_dim, kernel_size, groups)
        self.mid2 = ResidualTemporalBlock(c, c, emb_dim, kernel_size, groups)
        self.up = nn.ModuleList()
        for i in reversed(range(levels - 1)):
            w = widths[i]
            self.up.append(
                nn.ModuleList(
                    [
                        nn.ConvTranspose1d(c, c, 4, stride=2, padding=1),
                        ResidualTemporalBlock(c + w, w, emb_dim, kernel_size, groups),
                        ResidualTemporalBlock(w, w, emb_dim, kernel_size, groups),
                    ]
                )
            )
            c = w
        self.out = nn.Sequential(
            nn.Conv1d(c, c, kernel_size, padding=kernel_size // 2),
            nn.GroupNorm(groups, c),
            nn.Mish(),
            nn.Conv1d(c, dof, 1),
        )

    def embed(
        self,
        k: torch.Tensor,
        q_start: torch.Tensor,
        goal9: torch.Tensor,
        obstacles: torch.Tensor,
        mask: torch.Tensor,
        q_goal: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Condition embedding + timestep embedding ``[B, emb_dim]``."""
        obs = self.obstacles(obstacles, mask)
        parts = [q_start, goal9, obs]
        if self.condition_q_goal:
            if q_goal is None:
                raise ValueError("this network is conditioned on q_goal: pass q_goal [B, dof]")
            parts.insert(1, q_goal)
        c = self.cond(torch.cat(parts, dim=-1))
        return c + self.time(sinusoidal_embedding(k, self.emb_dim))

    def forward(
        self,
        x: torch.Tensor,
        k: torch.Tensor,
        q_start: torch.Tensor,
        goal9: torch.Tensor,
        obstacles: torch.Tensor,
        mask: torch.Tensor,
        q_goal: torch.Tensor | None = None,
    ) -> torch.Tensor:
        if x.ndim != 3 or x.shape[1:] != (self.horizon, self.dof):
            raise ValueError(
                f"x must be [batch, {self.horizon}, {self.dof}], got {tuple(x.shape)}"
            )
        emb = self.embed(k, q_start, goal9, obstacles, mask, q_goal)
        h = self.inp(x.transpose(1, 2))
        skips = []
        for b1, b2, down in self.down:
            h = b2(b1(h, emb), emb)
            skips.append(h)
            h = down(h)
        h = self.mid2(self.mid1(h, emb), emb)
        skips.pop()  # the deepest level feeds the middle blocks directly
        for up, b1, b2 in self.up:
            h = up(h)
            h = b2(b1(torch.cat([h, skips.pop()], dim=1), emb), emb)
        return self.out(h).transpose(1, 2)
