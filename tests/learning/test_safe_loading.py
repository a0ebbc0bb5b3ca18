"""A crafted checkpoint cannot run code: every loader uses weights_only unpickling."""

import pickle

import pytest
import torch

from hatraj.core.config import check_params
from hatraj.learning.consistency import ConsistencyModel
from hatraj.learning.ddpm import DiffusionModel
from hatraj.planner.planner import Planner


class _Payload:
    def __init__(self, target):
        self.target = target

    def __reduce__(self):
        return (open, (str(self.target), "w"))  # would create a file on unpickling


def test_malicious_checkpoint_is_refused_and_runs_nothing(tmp_path, params):
    target = tmp_path / "pwned"
    bad = tmp_path / "bad.ckpt"
    torch.save({"hyper_parameters": _Payload(target), "state_dict": {}}, bad)
    with pytest.raises(pickle.UnpicklingError):  # the raw torch default would run it
        torch.load(bad, weights_only=True)
    for load in (
        lambda: Planner.load(bad, device="cpu", params=params),
        lambda: DiffusionModel.from_checkpoint(bad),
        lambda: ConsistencyModel.from_checkpoint(bad),
    ):
        with pytest.raises(ValueError, match="not a safe hatraj checkpoint"):
            load()
    assert not target.exists()


def test_checkpoint_for_another_format_or_robot_is_refused(
    tiny_train_params, tiny_splits, tmp_path
):
    from hatraj.learning.ddpm import CHECKPOINT_FORMAT
    from hatraj.learning.train import train_diffusion
    from hatraj.robot.factory import make_robot

    good = tmp_path / "diffusion-jerk.ckpt"
    train_diffusion(
        check_params(tiny_train_params),
        "jerk",
        tiny_splits,
        good,
        tmp_path / "w",
        fast_dev_run=True,
    )
    ckpt = torch.load(good, weights_only=True)
    hp = ckpt["hyper_parameters"]
    assert hp["checkpoint_format"] == CHECKPOINT_FORMAT
    assert hp["robot_digest"] == make_robot(check_params(tiny_train_params).robot).digest
    DiffusionModel.from_checkpoint(good)  # fits
    for key, value, message in (
        ("checkpoint_format", CHECKPOINT_FORMAT + 1, "checkpoint format"),
        ("robot_digest", "0" * 16, "another robot model"),
    ):
        bad = tmp_path / f"bad-{key}.ckpt"
        torch.save(dict(ckpt, hyper_parameters=dict(hp, **{key: value})), bad)
        with pytest.raises(ValueError, match=message):
            DiffusionModel.from_checkpoint(bad)
        with pytest.raises(ValueError, match=message):
            Planner.load(bad, device="cpu", params=tiny_train_params)
