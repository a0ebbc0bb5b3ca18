"""Shared fixtures: the real ``params.yaml``, shrunk for fast tests."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from hatraj.components import make_collision_model
from hatraj.config import IKConfig, SceneConfig, from_params, load_params

ROOT = Path(__file__).resolve().parents[1]


def shrink(params: dict) -> dict:
    """The real config with the expensive knobs turned down (same code paths)."""
    p = copy.deepcopy(params)
    if "generate" in p:
        p["generate"].update(n_scenes=24, shard_size=8, workers=1)
    if "split" in p:
        p["split"].update(train=3, val=1, test=1)
    return p


@pytest.fixture(scope="session")
def params() -> dict:
    return shrink(load_params(ROOT / "params.yaml"))


@pytest.fixture(scope="session")
def collision(params):
    return make_collision_model(params)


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
