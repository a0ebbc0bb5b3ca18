"""A crafted checkpoint cannot run code: every loader uses weights_only unpickling."""

import pickle

import pytest
import torch

from hatraj.consistency import ConsistencyDistiller
from hatraj.ddpm import DiffusionPlanner
from hatraj.planner import Planner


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
        lambda: DiffusionPlanner.from_checkpoint(bad),
        lambda: ConsistencyDistiller.from_checkpoint(bad),
    ):
        with pytest.raises(ValueError, match="not a safe hatraj checkpoint"):
            load()
    assert not target.exists()
