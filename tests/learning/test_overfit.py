"""The chain learns: a teacher trained on 8 trajectories reproduces them, and so does its
4-step distilled student (the learned-planner issue's overfit test)."""

import copy

import numpy as np
import pytest
import torch

from hatraj.core.config import check_params
from hatraj.learning.condition import Condition
from hatraj.learning.consistency import ConsistencyModel
from hatraj.learning.datamodule import TrajectoryDataModule, collate_scenes
from hatraj.learning.ddpm import DiffusionModel
from hatraj.learning.distill import distill_consistency
from hatraj.learning.train import train_diffusion
from hatraj.robot.kinematics import forward_kinematics
from hatraj.sampling import sample
from tests.conftest import synthetic_rows


def _curved_splits(tmp, horizon=16, n=8):
    """8 training scenes whose trajectories bend away from the joint line by a
    scene-dependent amount (the residual the network must learn), repeated 256x (few epochs:
    Lightning's per-epoch validation and checkpointing would dominate)."""
    from hatraj.data.dataset import rows_to_table, write_table_atomic

    rows = synthetic_rows(n, horizon, seed=3)
    s = np.linspace(0, 1, horizon)[:, None]
    for i, r in enumerate(rows):
        a, b = np.asarray(r["q_start"]), np.asarray(r["q_goal"])
        bump = 0.4 * np.sin(np.pi * s) * np.cos(np.arange(6) + i)[None]
        r["trajectory"] = (a + s * (b - a) + bump).reshape(-1).tolist()
    for name, part in (("train", rows * 256), ("val", rows)):
        write_table_atomic(rows_to_table(part), tmp / f"{name}.parquet")
    return tmp


@pytest.mark.slow
def test_teacher_and_student_reproduce_their_training_trajectories(params, tmp_path):
    splits = _curved_splits(tmp_path)
    p = copy.deepcopy(params)
    p["model"].update(base_width=32, dim_mults=[1, 2], emb_dim=64, obstacle_dim=32)
    p["diffusion"].update(steps=200, beta_start=1e-4, beta_end=0.03)
    p["train"].update(batch_size=32, max_epochs=25, lr=1e-3)
    p["distill"].update(
        batch_size=32,
        max_epochs=8,
        lr=2e-4,
        sample_timesteps=[199, 132, 66, 0],
    )
    train_diffusion(check_params(p), "nojerk", splits, tmp_path / "d.ckpt", tmp_path / "w1")
    teacher = DiffusionModel.from_checkpoint(tmp_path / "d.ckpt")
    dm = TrajectoryDataModule(splits, 8, 0, 0, residual=True)
    dm.setup()
    batch = collate_scenes([dm.val_ds[i] for i in range(8)])
    cond = Condition.from_batch(batch)
    ref = batch["trajectory"]
    g = torch.Generator().manual_seed(0)
    q = sample(teacher, cond, 4, generator=g).trajectories  # [8, 4, T, 6], unguided
    err = (q - ref[:, None]).pow(2).mean((-1, -2)).sqrt()
    assert float(err.median()) < 0.05, err
    chain = teacher.chain
    ee = forward_kinematics(chain, q.double().numpy()).ee_pos
    ee_ref = forward_kinematics(chain, ref.double().numpy()).ee_pos[:, None]
    assert np.median(np.linalg.norm(ee[..., -1, :] - ee_ref[..., -1, :], axis=-1)) < 0.02
    distill_consistency(
        check_params(p),
        "nojerk",
        tmp_path / "d.ckpt",
        splits,
        tmp_path / "c.ckpt",
        tmp_path / "w2",
    )
    student = ConsistencyModel.from_checkpoint(tmp_path / "c.ckpt")
    qs = sample(student, cond, 4, generator=torch.Generator().manual_seed(0)).trajectories
    ee_s = forward_kinematics(chain, qs.double().numpy()).ee_pos
    dev = np.linalg.norm(ee_s - ee_ref, axis=-1).max(-1)  # worst waypoint per sample
    assert np.median(dev) < 0.03, dev
