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
from torch.utils.data import DataLoader, Dataset

from hatraj.dataset import read_table, trajectories

__all__ = ["FeatureNormalizer", "TrajectoryDataModule", "TrajectoryDataset", "collate_scenes"]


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
    out = {k: torch.stack([it[k] for it in items]) for k in ("q_start", "goal_pose9")}
    if "trajectory" in items[0]:
        out["trajectory"] = torch.stack([it["trajectory"] for it in items])
    out["capsules"] = caps
    out["capsule_mask"] = mask
    return out


class FeatureNormalizer(nn.Module):
    """Per-feature mean/std for joints (trajectory and q_start share them), the 9-D goal and
    the 7-D capsule features. Buffers only: saved with the model's state dict."""

    def __init__(self) -> None:
        super().__init__()
        for name, dim in (("joint", 6), ("goal", 9), ("capsule", 7)):
            self.register_buffer(f"{name}_mean", torch.zeros(dim))
            self.register_buffer(f"{name}_std", torch.ones(dim))

    @torch.no_grad()
    def fit(self, ds: TrajectoryDataset, eps: float = 1e-3) -> FeatureNormalizer:
        joints = ds.traj.reshape(-1, 6)
        caps = torch.cat(ds.caps) if ds.caps else torch.zeros(1, 7)
        for name, x in (("joint", joints), ("goal", ds.goal), ("capsule", caps)):
            getattr(self, f"{name}_mean").copy_(x.mean(0))
            getattr(self, f"{name}_std").copy_(x.std(0).clamp_min(eps) if len(x) > 1 else 1.0)
        return self

    def joints(self, q: torch.Tensor) -> torch.Tensor:
        return (q - self.joint_mean) / self.joint_std

    def joints_inv(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.joint_std + self.joint_mean

    def goal(self, g: torch.Tensor) -> torch.Tensor:
        return (g - self.goal_mean) / self.goal_std

    def capsules(self, c: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return ((c - self.capsule_mean) / self.capsule_std) * mask[..., None]


class TrajectoryDataModule(L.LightningDataModule):
    """``data/splits/{train,val}.parquet`` as loaders; ``normalizer`` fitted on train."""

    def __init__(self, split_dir: str | Path, batch_size: int, num_workers: int, seed: int):
        super().__init__()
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
            self.normalizer.fit(self.train_ds)

    @property
    def horizon(self) -> int:
        self.setup()
        return int(self.train_ds.traj.shape[1])

    def train_dataloader(self) -> DataLoader:
        g = torch.Generator().manual_seed(self.seed)
        return DataLoader(
            self.train_ds,
            self.batch_size,
            shuffle=True,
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
