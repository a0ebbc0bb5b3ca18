"""Every ``hatraj`` subcommand from a folder holding only a checkpoint and its input: the
checkpoint carries its params, the package its defaults; bad overrides exit 2 naming the
key."""

from __future__ import annotations

import json
import shutil

import pytest

from hatraj.cli import main

SCENE = {  # the README's example scene
    "scene_id": "demo",
    "q_start": [0.0, -1.57, 1.2, -1.2, -1.57, 0.0],
    "goal_position": [0.35, 0.20, 0.30],
    "goal_rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
    "capsules": [{"name": "torso", "p1": [0.7, 0.1, 0.0], "p2": [0.7, 0.1, 0.5], "radius": 0.15}],
}


@pytest.fixture()
def bare(ckpts, tmp_path, monkeypatch):
    """An empty working folder with a copy of the tiny consistency checkpoint."""
    d, _ = ckpts
    shutil.copy(d / "consistency-jerk.ckpt", tmp_path / "model.ckpt")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_every_subcommand_runs_without_a_params_file(bare, capsys):
    assert not (bare / "params.yaml").exists()
    # scenes: the packaged defaults, or the checkpoint's params
    assert main(["scenes", "--n", "2", "--seed", "4242", "--out", "s.jsonl"]) == 0
    assert (
        main(
            [
                "scenes",
                "--n",
                "1",
                "--seed",
                "7",
                "--checkpoint",
                "model.ckpt",
                "--out",
                "one.jsonl",
            ]
        )
        == 0
    )
    assert len((bare / "s.jsonl").read_text().splitlines()) == 2
    code = main(
        [
            "plan",
            "s.jsonl",
            "--checkpoint",
            "model.ckpt",
            "--device",
            "cpu",
            "--fallback",
            "rrtconnect",
            "--out",
            "r.jsonl",
        ]
    )
    assert code in (0, 1)
    rows = [json.loads(x) for x in (bare / "r.jsonl").read_text().splitlines()]
    assert len(rows) == 2 and all(r["checkpoint"] == "model.ckpt" for r in rows)
    planned = [r for r in rows if r["trajectory"] is not None]
    assert planned, "the fallback plans these scenes"
    sid = planned[0]["scene_id"]
    for fmt, out in (("urscript", "m.script"), ("json", "m.json"), ("rosbag2", "bag")):
        assert main(["export", "r.jsonl", "--scene-id", sid, "--format", fmt, "--out", out]) == 0
    assert (bare / "m.script").read_text().startswith("def hatraj_motion")
    assert (bare / "bag" / "metadata.yaml").is_file()
    assert (
        main(
            ["show", "s.jsonl", "r.jsonl", "--scene-id", sid, "--out", "v.png", "--html", "v.html"]
        )
        == 0
    )
    assert (bare / "v.png").stat().st_size > 0
    html = (bare / "v.html").read_text()
    label = planned[0]["sampler"] + (" + RRTConnect" if planned[0]["fallback_used"] else "")
    assert f"{label} (model.ckpt)" in html and "r.jsonl" not in html
    first = json.loads((bare / "s.jsonl").read_text().splitlines()[0])
    (bare / "still.json").write_text(json.dumps(first))
    code = main(
        [
            "follow",
            "still.json",
            "--checkpoint",
            "model.ckpt",
            "--device",
            "cpu",
            "-S",
            "follow.settle_s=1.0",
            "--no-monitor",
            "--out",
            "f.jsonl",
        ]
    )
    assert code in (0, 1)
    row = json.loads((bare / "f.jsonl").read_text())
    assert row["checkpoint"] == "model.ckpt" and not row["monitored"]  # the worst-case bound
    # a monitored cell (the default): the monitor's record, drawn beside the scene by show
    argv = ["follow", "still.json", "--checkpoint", "model.ckpt", "--out", "m.jsonl"]
    assert main([*argv, "-S", "follow.settle_s=1.0"]) in (0, 1)
    row = json.loads((bare / "m.jsonl").read_text())
    assert row["monitored"] and len(row["monitor"]["override"]) == len(
        row["executed"]["positions"]
    )
    assert main(["show", "still.json", "m.jsonl", "--out", "w.png"]) == 0
    assert (bare / "w_monitor.png").stat().st_size > 0


@pytest.mark.parametrize(
    ("args", "named"),
    [
        (["-S", "planner.deadline_msx=3"], "planner.deadline_msx"),
        (["-S", "planner.deadline_ms=soon"], "planner.deadline_ms"),
        (["-S", "nosection.key=1"], "nosection.key"),
        (["-S", "planner"], "section.key=value"),
        (["--params", "missing.yaml"], "missing.yaml"),
    ],
)
def test_bad_overrides_exit_2_naming_the_key(bare, capsys, args, named):
    (bare / "s.jsonl").write_text(json.dumps(SCENE) + "\n")
    assert main(["scenes", "--n", "1", *args, "--out", "x.jsonl"]) == 2
    assert named in capsys.readouterr().err
    assert main(["plan", "s.jsonl", "--checkpoint", "model.ckpt", *args, "--out", "r.jsonl"]) == 2
    assert named in capsys.readouterr().err
    assert not (bare / "x.jsonl").exists() and not (bare / "r.jsonl").exists()


def test_a_partial_params_file_sets_only_its_keys(bare, capsys):
    (bare / "p.yaml").write_text("scene:\n  extra_obstacles: 2\n")
    assert (
        main(["scenes", "--n", "1", "--seed", "3", "--params", "p.yaml", "--out", "s.jsonl"]) == 0
    )
    scene = json.loads((bare / "s.jsonl").read_text())
    assert len(scene["capsules"]) == 3 + 2
    (bare / "bad.yaml").write_text("scene:\n  extra_obstaclez: 2\n")
    assert main(["scenes", "--n", "1", "--params", "bad.yaml", "--out", "t.jsonl"]) == 2
    assert "scene.extra_obstaclez" in capsys.readouterr().err


def test_an_older_checkpoint_without_params_names_the_fix(bare, capsys, params):
    import torch

    from hatraj.core.config import ConfigError
    from hatraj.planner.planner import Planner

    ck = torch.load(bare / "model.ckpt", weights_only=True)
    del ck["hyper_parameters"]["params"]
    torch.save(ck, bare / "old.ckpt")
    with pytest.raises(ConfigError, match=r"carries no params.*--params"):
        Planner.load(bare / "old.ckpt", device="cpu")
    (bare / "s.jsonl").write_text(json.dumps(SCENE) + "\n")
    assert main(["plan", "s.jsonl", "--checkpoint", "old.ckpt", "--out", "r.jsonl"]) == 2
    assert "carries no params" in capsys.readouterr().err
    (bare / "p.yaml").write_text(json.dumps(params))  # JSON is YAML: the full params file
    assert Planner.load(bare / "old.ckpt", device="cpu", params=bare / "p.yaml") is not None
