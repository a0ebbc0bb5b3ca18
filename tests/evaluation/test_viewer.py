"""The interactive viewer: page content, posing, the CLI, and the page in a real browser."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from hatraj.cli import main
from hatraj.core.config import ViewerConfig, from_params
from hatraj.data.scene import Scene, sample_human
from hatraj.evaluation.viewer import COLORS, robot_drawing, viewer_html, write_viewer
from hatraj.robot.kinematics import forward_kinematics

T = 24


@pytest.fixture(scope="module")
def viewer_cfg(params) -> ViewerConfig:
    return from_params(ViewerConfig, params["viewer"], "viewer")


@pytest.fixture(scope="module")
def scene(scene_cfg) -> Scene:
    s = sample_human(scene_cfg, np.random.default_rng(3))
    return Scene(
        "viewer-test",
        np.array([0.0, -1.6, 1.6, -1.5, -1.6, 0.0]),
        s["goal_position"],
        s["goal_rotation"],
        s["capsules"],
        list(s["capsule_names"]),
    )


def _traj(scene: Scene) -> np.ndarray:
    return scene.q_start + np.linspace(0, 1, T)[:, None] * np.array(
        [0.9, 0.4, -0.5, 0.3, 0.6, 0.2]
    )


def _data(html: str) -> dict:
    m = re.search(r"<script type='application/json' id='hatraj-data'>(.*?)</script>", html, re.S)
    assert m is not None
    return json.loads(m.group(1))


def test_page_holds_every_frame_and_poses_like_fk(collision, scene, viewer_cfg) -> None:
    q = _traj(scene)
    html = viewer_html(
        collision, scene, {"a": q, "b": q[::-1].copy(), "c": None}, 0.04, viewer_cfg
    )
    d = _data(html)
    assert [m["label"] for m in d["methods"]] == ["a", "b"]
    assert all(len(m["transforms"]) == T and len(m["ee"]) == T for m in d["methods"])
    assert "no plan: c" in html
    assert re.search(r"<script[^>]*\bsrc=", html) is None  # offline: plotly.js inlined
    # the page's posing (joint transform x local vertex) reproduces the kinematics
    drawing = robot_drawing(collision, viewer_cfg)
    V = np.asarray(d["robot"]["vertices"]).reshape(-1, 3)
    assert len(V) == len(drawing.body) == len(d["robot"]["body"])
    tf = np.asarray(d["methods"][0]["transforms"][T - 1]).reshape(-1, 3, 4)
    world = np.einsum("vij,vj->vi", tf[drawing.body, :, :3], V) + tf[drawing.body, :, 3]
    fk = forward_kinematics(collision.chain, q[T - 1])
    ee = np.asarray(d["methods"][0]["ee"][T - 1])
    assert np.allclose(ee, fk.ee_pos, atol=1e-4)
    tool = world[drawing.tool]  # the plate cylinder: its face centre at the EE, its rim at r
    r_tool = collision.robot.cfg.tool_radius
    dist = np.linalg.norm(tool - ee, axis=1)
    assert dist.min() == pytest.approx(0.0, abs=1e-4)  # the page rounds its transforms
    on_face = np.abs((tool - ee) @ fk.ee_rot[:, 2]) < 1e-4
    assert dist[on_face].max() == pytest.approx(r_tool, abs=1e-4)
    # the base stays put, the wrist moves with the trajectory
    tf0 = np.asarray(d["methods"][0]["transforms"][0]).reshape(-1, 3, 4)
    assert np.allclose(tf0[0], tf[0])
    assert not np.allclose(tf0[6], tf[6])
    with pytest.raises(ValueError, match=r"'bad'.*shape"):
        viewer_html(collision, scene, {"bad": q[:, :5]}, 0.04, viewer_cfg)
    with pytest.raises(ValueError, match="non-finite"):
        viewer_html(collision, scene, {"bad": q * np.nan}, 0.04, viewer_cfg)


def test_show_html_cli(collision, scene, params, tmp_path, capsys) -> None:
    import yaml

    from hatraj.data.scene import scene_to_dict

    params_file = tmp_path / "params.yaml"
    params_file.write_text(yaml.safe_dump(params))
    scene_file = tmp_path / "scene.json"
    scene_file.write_text(json.dumps(scene_to_dict(scene)))
    results = tmp_path / "results.jsonl"
    results.write_text(
        json.dumps({"scene_id": scene.scene_id, "trajectory": _traj(scene).tolist()}) + "\n"
    )
    out = tmp_path / "view.html"

    def show(html: Path) -> int:
        return main(["show", str(scene_file), str(results), "--params", str(params_file),
                     "--html", str(html)])  # fmt: skip

    assert show(out) == 0
    assert len(_data(out.read_text())["methods"][0]["transforms"]) == T
    assert not (tmp_path / "scene.png").exists()  # --html alone writes no PNG
    # bad input: exit 2 with a message naming the problem, nothing written
    bad = tmp_path / "bad.html"
    for content, msg in (
        (json.dumps({"scene_id": scene.scene_id, "trajectory": [[0.0] * 5] * 4}), r"\[T, 6\]"),
        (json.dumps({"scene_id": "other", "trajectory": _traj(scene).tolist()}), "no trajectory"),
        ("{not json", "not JSON"),
        (json.dumps({"scene_id": scene.scene_id, "trajectory": [[0.0] * 6, [1.0]]}), "ragged"),
    ):
        results.write_text(content + "\n")
        assert show(bad) == 2
        assert re.search(msg, capsys.readouterr().err)
        assert not bad.exists()
    assert main(["show", str(scene_file), "--scene-id", "nope", "--html", str(bad)]) == 2
    assert "no valid scene with id 'nope'" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if shutil.which(name):
            return shutil.which(name)
    return None


def _browse(binary: str, url: str, profile: Path, *extra: str) -> subprocess.CompletedProcess:
    cmd = [
        binary,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        f"--user-data-dir={profile}",
        "--window-size=1000,800",
        "--virtual-time-budget=10000",
        *extra,
        url,
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


def _hex(c: str) -> np.ndarray:
    return np.array([int(c[i : i + 2], 16) for i in (1, 3, 5)], dtype=float)


def test_viewer_in_headless_chromium(collision, scene, viewer_cfg, tmp_path) -> None:
    """Opened as a person would: it draws, the robot and the human are visible, the frame
    count is T, and moving the time slider (the address's #t=) moves the robot."""
    binary = _chromium()
    if binary is None:
        pytest.skip("no Chromium: install Debian's `chromium` package (.ci/run does)")
    from PIL import Image

    page = write_viewer(
        viewer_html(collision, scene, {"plan": _traj(scene)}, 0.04, viewer_cfg),
        tmp_path / "v.html",
    )
    dom = _browse(binary, f"{page.as_uri()}#t=5", tmp_path / "p0", "--dump-dom")
    body = re.search(r"<body[^>]*>", dom.stdout)
    assert body is not None, dom.stderr[-2000:]
    attrs = dict(re.findall(r'data-(\w+)="([^"]*)"', body.group(0)))
    assert attrs.get("ready") == "1", body.group(0)
    assert int(attrs["frames"]) == T and int(attrs["methods"]) == 1 and int(attrs["frame"]) == 5

    shots = []
    for t in (0, T - 1):
        png = tmp_path / f"t{t}.png"
        _browse(binary, f"{page.as_uri()}#t={t}", tmp_path / f"p{t + 1}", f"--screenshot={png}")
        assert png.exists() and png.stat().st_size > 10_000
        shots.append(np.asarray(Image.open(png).convert("RGB"), dtype=float))
    img = shots[0]
    assert (img.std(axis=(0, 1)) > 10).all() and (img.sum(-1) < 600).mean() > 0.01  # not blank

    def share(rgb: np.ndarray, color: str) -> float:
        return float((np.abs(rgb - _hex(COLORS[color])).max(-1) < 60).mean())

    # shaded surfaces stay within reach of their base colour
    robot = [share(s, "robot") for s in shots]
    assert min(robot) > 0.002, robot
    assert share(img, "human") + share(img, "torso") > 0.005
    diff = np.abs(shots[0] - shots[1]).max(-1) > 40
    assert diff.mean() > 0.002  # the robot moved between the first and last frame


def test_moving_scene_page_carries_the_human_keyframes(collision, scene, viewer_cfg) -> None:
    from hatraj.data.human_motion import HumanMotion

    later = scene.capsules.copy()
    later[:, [0, 3]] -= 0.1  # the human steps 10 cm toward the robot
    hm = HumanMotion(np.array([0.0, 0.5]), np.stack([scene.capsules, later]),
                     tuple(scene.capsule_names))  # fmt: skip
    moving = Scene("moving", scene.q_start, scene.goal_position, scene.goal_rotation,
                   scene.capsules, list(scene.capsule_names), hm)  # fmt: skip
    data = _data(viewer_html(collision, moving, {"plan": _traj(scene)}, 0.04, viewer_cfg))
    human = data["human"]
    assert human["t"] == [0.0, 0.5] and len(human["traces"]) == len(scene.capsule_names)
    v0, v1 = (np.asarray(human["vertices"][k][0]) for k in (0, 1))
    assert v0.shape == v1.shape and v0.shape[1] == 3
    np.testing.assert_allclose(v1[:, 0] - v0[:, 0], -0.1, atol=1e-3)  # rigidly moved meshes
    assert _data(viewer_html(collision, scene, {}, 0.04, viewer_cfg))["human"] is None
