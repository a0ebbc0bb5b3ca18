"""Training data: Parquet splits -> padded batches, and the feature normalizer.

A batch is a dict of tensors: ``trajectory [B, T, 6]`` (rad), ``q_start [B, 6]`` (rad),
``goal_pose9 [B, 9]``, ``capsules [B, N_max, 7]`` (zero-padded) and ``capsule_mask
[B, N_max]`` (False = padding). Normalization is fitted on the train split only and lives in
the model (``FeatureNormalizer`` buffers), so it is saved inside every checkpoint.
"""

from __future__ import annotations

from pathlib import Path

import lightning as L
import numpy as np
import pyarrow as pa
import torch
from torch import nn
from torch.utils.data import DataLoader, Dataset, Sampler

from hatraj.data.dataset import read_table, trajectories

__all__ = [
    "EpochShuffle",
    "FeatureNormalizer",
    "TrajectoryDataModule",
    "TrajectoryDataset",
    "collate_scenes",
    "straight_line",
]


class TrajectoryDataset(Dataset):
    """Rows of a dataset table as tensors (float32)."""

    def __init__(self, table: pa.Table) -> None:
        self.traj = torch.tensor(trajectories(table), dtype=torch.float32)
        self.q_start = torch.tensor(
            np.asarray(table.column("q_start").to_pylist(), float), dtype=torch.float32
        )
        self.goal = torch.tensor(
            np.asarray(table.column("goal_pose9").to_pylist(), float), dtype=torch.float32
        )
        self.q_goal = torch.tensor(
            np.asarray(table.column("q_goal").to_pylist(), float), dtype=torch.float32
        )
        self.caps = [
            torch.tensor(c, dtype=torch.float32).reshape(-1, 7)
            for c in table.column("capsules").to_pylist()
        ]

    def __len__(self) -> int:
        return len(self.traj)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        return {
            "trajectory": self.traj[i],
            "q_start": self.q_start[i],
            "goal_pose9": self.goal[i],
            "q_goal": self.q_goal[i],
            "capsules": self.caps[i],
        }


def collate_scenes(items: list[dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    """Stack items; pad the variable-size capsule sets to the batch maximum with a mask."""
    n_max = max(it["capsules"].shape[0] for it in items)
    caps = torch.zeros(len(items), n_max, 7)
    mask = torch.zeros(len(items), n_max, dtype=torch.bool)
    for b, it in enumerate(items):
        n = it["capsules"].shape[0]
        caps[b, :n] = it["capsules"]
        mask[b, :n] = True
    out = {k: torch.stack([it[k] for it in items]) for k in ("q_start", "goal_pose9", "q_goal")}
    if "trajectory" in items[0]:
        out["trajectory"] = torch.stack([it["trajectory"] for it in items])
    out["capsules"] = caps
    out["capsule_mask"] = mask
    return out


def straight_line(q_start: torch.Tensor, q_goal: torch.Tensor, horizon: int) -> torch.Tensor:
    """The joint-space line from ``q_start [B, 6]`` to ``q_goal [B, 6]``: ``[B, T, 6]``."""
    s = torch.linspace(0.0, 1.0, horizon, device=q_start.device, dtype=q_start.dtype)
    return q_start[:, None] + s[None, :, None] * (q_goal - q_start)[:, None]


class FeatureNormalizer(nn.Module):
    """Per-feature mean/std for joints (q_start and q_goal use them), the 9-D goal and the
    7-D capsule features, and the trajectory parameterization the network sees. Buffers
    only: saved with the model's state dict.

    Trajectory parameterization (``diffusion.parameterization``): ``absolute`` (the paper's):
    ``x = (q - mean) / std`` per joint; ``residual``: ``x = (q - line) / res_std``, the
    deviation from the straight joint line q_start -> q_goal, scaled by its per-joint std
    over the training set (both ends are then 0)."""

    def __init__(self) -> None:
        super().__init__()
        for name, dim in (("joint", 6), ("goal", 9), ("capsule", 7), ("res", 6)):
            self.register_buffer(f"{name}_mean", torch.zeros(dim))
            self.register_buffer(f"{name}_std", torch.ones(dim))
        self.register_buffer("residual", torch.zeros(()))

    @torch.no_grad()
    def fit(self, ds: TrajectoryDataset, eps: float, residual: bool = False) -> FeatureNormalizer:
        """Statistics of the train set ``ds``; ``eps`` is the smallest std kept."""
        joints = ds.traj.reshape(-1, 6)
        caps = torch.cat(ds.caps) if ds.caps else torch.zeros(1, 7)
        line = straight_line(ds.traj[:, 0], ds.traj[:, -1], ds.traj.shape[1])
        res = (ds.traj - line)[:, 1:-1].reshape(-1, 6)
        for name, x in (("joint", joints), ("goal", ds.goal), ("capsule", caps), ("res", res)):
            getattr(self, f"{name}_mean").copy_(x.mean(0))
            getattr(self, f"{name}_std").copy_(x.std(0).clamp_min(eps) if len(x) > 1 else 1.0)
        self.res_mean.zero_()  # the residual is centred on the line by construction
        self.residual.fill_(1.0 if residual else 0.0)
        return self

    @property
    def is_residual(self) -> bool:
        return bool(self.residual > 0.5)

    def joints(self, q: torch.Tensor) -> torch.Tensor:
        return (q - self.joint_mean) / self.joint_std

    def joints_inv(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.joint_std + self.joint_mean

    def encode(self, q: torch.Tensor, q_start: torch.Tensor, q_goal: torch.Tensor) -> torch.Tensor:
        """Trajectory ``q [B, T, 6]`` rad -> network space ``x [B, T, 6]``."""
        if self.is_residual:
            return (q - straight_line(q_start, q_goal, q.shape[1])) / self.res_std
        return self.joints(q)

    def decode(self, x: torch.Tensor, q_start: torch.Tensor, q_goal: torch.Tensor) -> torch.Tensor:
        """Network space ``x [B, T, 6]`` -> trajectory ``q [B, T, 6]`` rad."""
        if self.is_residual:
            return x * self.res_std + straight_line(q_start, q_goal, x.shape[1])
        return self.joints_inv(x)

    def goal(self, g: torch.Tensor) -> torch.Tensor:
        return (g - self.goal_mean) / self.goal_std

    def capsules(self, c: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return ((c - self.capsule_mean) / self.capsule_std) * mask[..., None]


class EpochShuffle(Sampler[int]):
    """A random permutation of ``range(n)`` that depends only on ``(seed, epoch)``: Lightning
    calls :meth:`set_epoch` before every epoch, so a run resumed at epoch e sees the same
    order as an uninterrupted one (a generator carried across epochs would restart)."""

    def __init__(self, n: int, seed: int) -> None:
        self.n = int(n)
        self.seed = int(seed)
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return self.n

    def __iter__(self):
        g = torch.Generator().manual_seed(self.seed * 100_003 + self.epoch)
        return iter(torch.randperm(self.n, generator=g).tolist())


class TrajectoryDataModule(L.LightningDataModule):
    """``data/splits/{train,val}.parquet`` as loaders; ``normalizer`` fitted on train."""

    def __init__(
        self,
        split_dir: str | Path,
        batch_size: int,
        num_workers: int,
        seed: int,
        residual: bool = False,
        norm_eps: float = 1e-3,
    ):
        super().__init__()
        self.residual = residual
        self.norm_eps = norm_eps
        self.split_dir = Path(split_dir)
        self.batch_size = batch_size
        self.num_workers = num_workers
        self.seed = seed
        self.train_ds: TrajectoryDataset | None = None
        self.val_ds: TrajectoryDataset | None = None
        self.normalizer = FeatureNormalizer()

    def setup(self, stage: str | None = None) -> None:
        if self.train_ds is None:
            self.train_ds = TrajectoryDataset(read_table(self.split_dir / "train.parquet"))
            self.val_ds = TrajectoryDataset(read_table(self.split_dir / "val.parquet"))
            if len(self.train_ds) == 0:
                raise ValueError(f"{self.split_dir}/train.parquet is empty: raise split.train")
            self.normalizer.fit(self.train_ds, self.norm_eps, self.residual)

    @property
    def horizon(self) -> int:
        self.setup()
        return int(self.train_ds.traj.shape[1])

    def train_dataloader(self) -> DataLoader:
        g = torch.Generator().manual_seed(self.seed)  # worker seeds only
        return DataLoader(
            self.train_ds,
            self.batch_size,
            sampler=EpochShuffle(len(self.train_ds), self.seed),
            generator=g,
            collate_fn=collate_scenes,
            num_workers=self.num_workers,
            drop_last=len(self.train_ds) > self.batch_size,
        )

    def val_dataloader(self) -> DataLoader:
        return DataLoader(
            self.val_ds,
            self.batch_size,
            shuffle=False,
            collate_fn=collate_scenes,
            num_workers=self.num_workers,
        )
