"""Shared fixtures: the real ``params.yaml``, shrunk for fast tests."""

from __future__ import annotations

import copy
import importlib.util
import os
from pathlib import Path

import numpy as np
import pytest

from hatraj.core.config import IKConfig, SceneConfig, check_params, from_params, load_params
from hatraj.robot.factory import make_collision_model

ROOT = Path(__file__).resolve().parents[1]


def pytest_configure(config) -> None:
    """Under ``pytest -n N`` (``make test``) each of the N workers gets its share of the
    cores for torch's intra-op threads, so N workers do not oversubscribe the machine."""
    workers = os.environ.get("PYTEST_XDIST_WORKER_COUNT")
    if workers:
        import torch

        torch.set_num_threads(max(1, (os.cpu_count() or 1) // int(workers)))


def shrink(params: dict) -> dict:
    """The real config with the expensive knobs turned down (same code paths)."""
    p = copy.deepcopy(params)
    if "generate" in p:
        p["generate"].update(n_scenes=24, shard_size=8, workers=1)
    if "split" in p:
        p["split"].update(train=3, val=1, test=1)
    if "model" in p:
        p["model"].update(base_width=16, dim_mults=[1, 2], emb_dim=32, obstacle_dim=32)
    if "diffusion" in p:
        p["diffusion"].update(steps=20, beta_start=1e-3, beta_end=0.3)  # alpha_bar_K ~ 0.05
    if "trainer" in p:
        p["trainer"].update(accelerator="cpu")
    if "train" in p:
        p["train"].update(batch_size=4, max_epochs=1)
    if "distill" in p:
        p["distill"].update(batch_size=4, max_epochs=1, sample_timesteps=[19, 13, 6, 0])
    if "evaluate" in p:
        p["evaluate"].update(
            n_candidates=4,
            diffusion_scenes=1,
            warmup=0,
            device="cpu",
            baselines=["ik_line", "rrtconnect"],
            shifted_families=["near_start"],
            shifted_scenes=1,
        )
    if "viewer" in p:
        p["viewer"].update(scenes=1)
    if "follow" in p:
        p["follow"].update(warm_timestep=6, n_scenes=2, settle_s=4.0)
    return p


@pytest.fixture(scope="session")
def params() -> dict:
    return shrink(load_params(ROOT / "params.yaml"))


def _sections(params: dict):
    """(robot, collision) typed sections of a params dict."""
    typed = check_params(params)
    return typed.robot, typed.collision


@pytest.fixture(scope="session")
def collision(params):
    return make_collision_model(*_sections(params))


@pytest.fixture(scope="session")
def robot(collision):
    return collision.robot


@pytest.fixture(scope="session")
def scene_cfg(params) -> SceneConfig:
    return from_params(SceneConfig, params["scene"], "scene")


@pytest.fixture(scope="session")
def ik_cfg(params) -> IKConfig:
    return from_params(IKConfig, params["ik"], "ik")


@pytest.fixture()
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


def load_benchmark(name: str):
    """The script ``benchmarks/<name>.py`` as a module (benchmarks are not a package; its
    folder goes on ``sys.path``, as when the script runs, for ``benchmarks/harness.py``)."""
    import sys

    if str(ROOT / "benchmarks") not in sys.path:
        sys.path.insert(0, str(ROOT / "benchmarks"))
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def synthetic_rows(n: int, horizon: int, seed: int = 0) -> list[dict]:
    """Dataset rows with straight joint-space trajectories and human capsules (fast)."""
    from hatraj.core.config import SceneConfig
    from hatraj.data.scene import goal_pose9, sample_human

    rng = np.random.default_rng(seed)
    cfg = from_params(SceneConfig, load_params(ROOT / "params.yaml")["scene"], "scene")
    rows = []
    for i in range(n):
        s = sample_human(cfg, rng)
        caps = s["capsules"][: 2 + i % 2]  # variable capsule counts
        a = rng.uniform(-2.0, 2.0, 6)
        b = a + rng.uniform(-0.8, 0.8, 6)
        traj = a + np.linspace(0, 1, horizon)[:, None] * (b - a)
        rows.append(
            {
                "scene_id": f"syn-{i:04d}",
                "planner": "rrt",
                "seed": i,
                "q_start": a.tolist(),
                "goal_position": s["goal_position"].tolist(),
                "goal_rotation": s["goal_rotation"].reshape(-1).tolist(),
                "goal_pose9": goal_pose9(s["goal_position"], s["goal_rotation"]).tolist(),
                "q_goal": b.tolist(),
                "goal_manipulability": 0.1,
                "capsules": caps.tolist(),
                "capsule_names": s["capsule_names"][: len(caps)],
                "trajectory": traj.reshape(-1).tolist(),
                "horizon": horizon,
                "plan_time_s": 0.0,
                "path_length_rad": float(np.linalg.norm(b - a)),
                "raw_waypoints": 2,
            }
        )
    return rows


@pytest.fixture(scope="session")
def tiny_splits(tmp_path_factory):
    """data/splits-like folder: 24 train, 8 val, 4 test synthetic rows, horizon 16."""
    from hatraj.data.dataset import rows_to_table, write_table_atomic

    out = tmp_path_factory.mktemp("splits")
    rows = synthetic_rows(36, 16)
    for name, part in (("train", rows[:24]), ("val", rows[24:32]), ("test", rows[32:])):
        write_table_atomic(rows_to_table(part), out / f"{name}.parquet")
    return out


@pytest.fixture(scope="session")
def tiny_train_params(params):
    """The real config with a small U-Net and short schedule (same code paths)."""
    p = copy.deepcopy(params)
    p["model"].update(base_width=16, dim_mults=[1, 2], emb_dim=32, obstacle_dim=32)
    p["diffusion"].update(steps=20, beta_start=1e-3, beta_end=0.3)
    p["trainer"].update(accelerator="cpu")
    p["train"].update(batch_size=8, max_epochs=1)
    return p


@pytest.fixture(scope="session")
def ckpts(tiny_train_params, tiny_splits, tmp_path_factory):
    """A tiny diffusion + consistency checkpoint pair (one fast-dev-run batch each)."""
    from hatraj.learning.distill import distill_consistency
    from hatraj.learning.train import train_diffusion

    p = copy.deepcopy(tiny_train_params)
    p["distill"].update(batch_size=8, max_epochs=1, sample_timesteps=[19, 13, 6, 0])
    d = tmp_path_factory.mktemp("models")
    train_diffusion(
        check_params(p),
        "jerk",
        tiny_splits,
        d / "diffusion-jerk.ckpt",
        d / "w1",
        fast_dev_run=True,
    )
    distill_consistency(
        check_params(p),
        "jerk",
        d / "diffusion-jerk.ckpt",
        tiny_splits,
        d / "consistency-jerk.ckpt",
        d / "w2",
        fast_dev_run=True,
    )
    return d, p
