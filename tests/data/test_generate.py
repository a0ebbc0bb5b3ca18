"""The `generate` stage on a tiny config: row invariants, worker-count independence, resume."""

import copy
import dataclasses

import numpy as np
import pyarrow.parquet as pq
import pytest

from hatraj.core.config import check_params
from hatraj.data.dataset import SCHEMA, read_table, trajectories
from hatraj.data.generate import run_generate, shard_path
from hatraj.robot.kinematics import forward_kinematics, rotation_angle


@pytest.fixture(scope="module")
def tiny(params):
    p = copy.deepcopy(params)
    p["generate"].update(workers=1)
    return p


@pytest.fixture(scope="module")
def generated(tiny, tmp_path_factory):
    out = tmp_path_factory.mktemp("gen1")
    report = run_generate(check_params(tiny), out)
    return out, report


def _content(out):
    """Shard tables without the wall-clock column (everything else is deterministic)."""
    return [
        pq.read_table(f).replace_schema_metadata(None).drop_columns(["plan_time_s"])
        for f in sorted(out.glob("*.parquet"))
    ]


def test_report_counts_every_scene(generated, tiny):
    out, rep = generated
    assert rep["scenes"] == tiny["generate"]["n_scenes"]
    assert rep["trajectories"] + rep["rejected"] == rep["scenes"]
    assert rep["trajectories"] >= 1
    assert sum(rep["planners"].values()) == rep["trajectories"]
    assert len(list(out.glob("shard-*.parquet"))) == 3


def test_rows_satisfy_the_dataset_invariants(generated, collision, tiny):
    out, _ = generated
    T = tiny["generate"]["horizon"]
    for f in sorted(out.glob("shard-*.parquet")):
        table = read_table(f)
        assert table.schema.remove_metadata().equals(SCHEMA)
        if len(table) == 0:
            continue
        trajs = trajectories(table)
        assert trajs.shape[1:] == (T, 6)
        for i, row in enumerate(table.to_pylist()):
            traj = trajs[i]
            assert np.array_equal(traj[0], row["q_start"])
            assert np.array_equal(traj[-1], row["q_goal"])
            assert np.all(np.abs(traj) <= np.pi)
            obs = np.asarray(row["capsules"])
            assert collision.trajectory_reason(traj, obs) == -1
            fk = forward_kinematics(collision.chain, traj[-1])
            goal_R = np.asarray(row["goal_rotation"]).reshape(3, 3)
            assert np.linalg.norm(fk.ee_pos - row["goal_position"]) < 1e-3
            assert np.degrees(rotation_angle(fk.ee_rot, goal_R)) < 0.1
            np.testing.assert_allclose(row["goal_pose9"][3:6], goal_R[:, 0])
            assert row["planner"] in ("rrt", "rrtstar")
            assert row["horizon"] == T


def test_same_dataset_with_two_workers_and_after_a_resume(generated, tiny, tmp_path):
    out1, _ = generated
    p2 = copy.deepcopy(tiny)
    p2["generate"]["workers"] = 2
    out2 = tmp_path / "gen2"
    run_generate(check_params(p2), out2)
    c1, c2 = _content(out1), _content(out2)
    assert len(c1) == len(c2) and all(a.equals(b) for a, b in zip(c1, c2))
    # a killed run: one shard missing, one half-written temp file left behind
    shard_path(out2, 1).unlink()
    (out2 / ".shard-00002.parquet.tmp-999").write_bytes(b"partial")
    rep = run_generate(check_params(p2), out2)
    assert rep["shards_resumed"] == 2 and rep["shards_run"] == 1
    assert not list(out2.glob(".shard-*"))
    c3 = _content(out2)
    assert all(a.equals(b) for a, b in zip(c1, c3))
    # changed params invalidate old shards
    p3 = copy.deepcopy(p2)
    p3["generate"]["n_scenes"] = 4
    rep = run_generate(check_params(p3), out2)
    assert rep["shards"] == 1 and len(list(out2.glob("shard-*.parquet"))) == 1


def test_draw_scenes_is_deterministic_valid_and_feeds_the_cli(
    params, collision, tmp_path, capsys, rng
):
    import json

    import yaml

    from hatraj.cli import main
    from hatraj.core.config import IKConfig, SceneConfig, from_params
    from hatraj.data.generate import draw_scenes
    from hatraj.data.scene import load_scenes
    from hatraj.robot.ik import solve_ik

    cfg = from_params(SceneConfig, params["scene"], "scene")
    a = draw_scenes(collision, cfg, 3, seed=5)
    b = draw_scenes(collision, cfg, 3, seed=5)
    assert [s.scene_id for s in a] == [s.scene_id for s in b]
    assert all(np.array_equal(x.q_start, y.q_start) for x, y in zip(a, b))
    assert all(collision.is_valid(s.q_start, s.capsules) for s in a)
    c = draw_scenes(collision, cfg, 3, seed=6)
    assert not np.array_equal(a[0].q_start, c[0].q_start)
    pf = tmp_path / "params.yaml"
    pf.write_text(yaml.safe_dump(params))
    out = tmp_path / "scenes.jsonl"
    argv = ["scenes", "--n", "3", "--seed", "5", "--params", str(pf), "--out", str(out)]
    assert main([*argv, "--raw"]) == 0  # the raw distribution: any goal
    loaded = load_scenes(out)
    assert [s.scene_id for s in loaded] == [s.scene_id for s in a]
    np.testing.assert_allclose(loaded[1].capsules, a[1].capsules)
    assert json.loads(out.read_text().splitlines()[0])["scene_id"] == a[0].scene_id
    assert main(["scenes", "--n", "0", "--params", str(pf), "--out", str(out)]) == 2
    # by default only what the dataset keeps: a goal with a valid IK solution
    ik_cfg = from_params(IKConfig, params["ik"], "ik")
    discarded: dict[str, int] = {}
    kept = draw_scenes(collision, cfg, 3, seed=5, ik_cfg=ik_cfg, discarded=discarded)
    assert main(argv) == 0
    assert [s.scene_id for s in load_scenes(out)] == [s.scene_id for s in kept]
    assert capsys.readouterr().out.count(f"{sum(discarded.values())} draws discarded") == 1
    for s in kept:
        ik = solve_ik(collision, s.goal_position, s.goal_rotation, ik_cfg, rng, s.capsules)
        assert ik.success
    # a configuration where no start is ever valid ends with a clear error, not a hang
    with pytest.raises(ValueError, match="max_start_tries"):
        draw_scenes(collision, dataclasses.replace(cfg, max_start_tries=0), 2, seed=5)


def test_independent_judge_dataset_rows_are_mesh_collision_free(generated, collision):
    """Every stored trajectory re-checked outside the project's collision code
    (:func:`tests.judge.judge_trajectory`): the capsule model must be conservative on real
    outputs."""
    from tests.judge import judge_trajectory

    out, _ = generated
    checked = 0
    for f in sorted(out.glob("shard-*.parquet")):
        table = read_table(f)
        for traj, row in zip(trajectories(table), table.to_pylist()):
            self_min, env_min = judge_trajectory(collision, traj, row["capsules"])
            assert self_min > 0 and env_min >= collision.cfg.clearance - 1e-3, row["scene_id"]
            checked += 1
    assert checked > 0


def test_near_start_fraction_draws_valid_starts_that_close_to_something(params, collision):
    """``scene.near_start_fraction``: 1 draws every start ``scene.near_start_distance`` from
    something on the meshes (and strictly valid); 0 draws no random number for it (the
    uniform starts of before, whatever the distance range says)."""
    from hatraj.core.config import SceneConfig, from_params
    from hatraj.data.generate import draw_scene

    cfg = from_params(SceneConfig, params["scene"], "scene")
    near = dataclasses.replace(cfg, near_start_fraction=1.0, near_start_distance=(0.012, 0.02))
    lo, hi = near.near_start_distance
    for seed in range(3):
        scene, q = draw_scene(collision, near, np.random.default_rng(seed))
        assert q is not None and collision.is_valid(q, scene["capsules"])
        d = collision.exact.min_distance(q[None], scene["capsules"], below=0.05)
        assert lo - 1e-4 <= d <= hi + 1e-4, d
    off = dataclasses.replace(cfg, near_start_fraction=0.0, near_start_distance=(0.02, 0.05))
    for seed in range(3):
        _, a = draw_scene(collision, cfg, np.random.default_rng(seed))
        _, b = draw_scene(collision, off, np.random.default_rng(seed))
        np.testing.assert_array_equal(a, b)
    bad = dict(params["scene"], near_start_fraction=1.5)
    with pytest.raises(ValueError, match=r"scene\.near_start_fraction"):
        from_params(SceneConfig, bad, "scene")
