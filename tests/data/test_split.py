import numpy as np
import pytest

from hatraj.core.config import SplitConfig
from hatraj.data.dataset import rows_to_table, write_table_atomic
from hatraj.data.split import SplitError, split_dataset


def _row(i):
    return {
        "scene_id": f"s{i:03d}",
        "planner": "rrt" if i % 5 == 0 else "rrtstar",
        "seed": i,
        "q_start": [0.0] * 6,
        "goal_position": [0.0] * 3,
        "goal_rotation": np.eye(3).reshape(-1).tolist(),
        "goal_pose9": [0.0] * 9,
        "q_goal": [0.0] * 6,
        "goal_manipulability": 0.1,
        "capsules": [[0.0] * 7],
        "capsule_names": ["torso"],
        "trajectory": [0.0] * 24,
        "horizon": 4,
        "plan_time_s": 0.1,
        "path_length_rad": 0.0,
        "raw_waypoints": 2,
    }


@pytest.fixture()
def shards(tmp_path):
    files = []
    for s in range(3):
        f = tmp_path / f"shard-{s:05d}.parquet"
        write_table_atomic(rows_to_table([_row(10 * s + i) for i in range(10)]), f)
        files.append(f)
    return files


def test_split_counts_disjoint_and_deterministic(shards):
    cfg = SplitConfig(train=20, val=5, test=3, seed=1)
    tables, rep = split_dataset(shards, cfg)
    ids = {k: set(t.column("scene_id").to_pylist()) for k, t in tables.items()}
    assert {k: len(v) for k, v in ids.items()} == {"train": 20, "val": 5, "test": 3}
    assert not (ids["train"] & ids["val"]) and not (ids["train"] & ids["test"])
    assert not (ids["val"] & ids["test"])
    assert rep["unused"] == 2 and rep["available"] == 30
    again, _ = split_dataset(list(reversed(shards)), cfg)
    assert all(again[k].equals(tables[k]) for k in tables)
    other, _ = split_dataset(shards, SplitConfig(train=20, val=5, test=3, seed=2))
    assert set(other["test"].column("scene_id").to_pylist()) != ids["test"]


def test_split_asking_for_too_much_is_an_error(shards):
    with pytest.raises(SplitError, match=r"asks for 31 .* has 30"):
        split_dataset(shards, SplitConfig(train=25, val=5, test=1, seed=1))
    with pytest.raises(SplitError, match="run the generate stage"):
        split_dataset([], SplitConfig(train=1, val=0, test=0, seed=1))
