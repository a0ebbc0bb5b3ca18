import dataclasses
import json

import numpy as np
import pytest

from hatraj.cli import main
from hatraj.data.scene import Scene, SceneError, scene_to_dict
from hatraj.planner.planner import Planner
from hatraj.robot.kinematics import forward_kinematics

UP = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])


def _scene(collision, sid="demo"):
    goal_q = UP + np.array([0.4, 0.3, -0.5, 0.2, 0.3, 0.1])
    fk = forward_kinematics(collision.chain, goal_q)
    caps = np.array([[0.8, 0.3, 0.0, 0.8, 0.3, 0.5, 0.15]])
    return Scene(sid, UP.copy(), fk.ee_pos, fk.ee_rot, caps, ["torso"])


def test_planner_api_both_samplers_and_fallback(ckpts, collision):
    d, p = ckpts
    planner = Planner.load(d / "consistency-jerk.ckpt", device="cpu", params=p)
    scene = _scene(collision)
    r = planner.plan(scene, n_candidates=8, seed=1)
    assert r.sampler == "consistency" and r.dt == p["jerk"]["dt"]
    assert set(r.timing_ms) >= {"ik", "sampling", "guidance", "refinement", "checks", "total"}
    assert r.n_valid_candidates >= 0 and isinstance(r.success_strict, bool)
    # an untrained model rarely reaches the goal: the fallback makes the planner complete
    r = planner.plan(scene, n_candidates=4, seed=1, fallback="rrtconnect")
    assert r.success_strict
    assert r.trajectory.ndim == 2 and r.trajectory.shape[1] == 6
    np.testing.assert_array_equal(r.trajectory[0], scene.q_start)
    assert collision.trajectory_reason(r.trajectory, scene.capsules) == -1
    from tests.judge import judge_trajectory  # the planner's output, judged independently

    self_min, env_min = judge_trajectory(collision, r.trajectory, scene.capsules)
    assert self_min > 0 and env_min >= collision.cfg.clearance - 1e-3
    rd = planner.plan(scene, n_candidates=3, sampler="diffusion", seed=1)
    assert rd.sampler == "diffusion"
    batch = planner.plan_batch([scene, _scene(collision, "b")], n_candidates=3, steps=2)
    assert [b.scene_id for b in batch] == ["demo", "b"]
    with pytest.raises(ValueError, match="sampler"):
        planner.plan(scene, sampler="ddim")
    diff_only = Planner.load(d / "diffusion-jerk.ckpt", device="cpu", params=p)
    with pytest.raises(ValueError, match="diffusion checkpoint"):
        diff_only.plan(scene)
    with pytest.raises(FileNotFoundError, match="checkpoint not found"):
        Planner.load(d / "nope.ckpt", params=p)


def test_cli_plans_good_scenes_and_reports_bad_ones(ckpts, collision, tmp_path, capsys):
    d, p = ckpts
    import yaml

    params_file = tmp_path / "params.yaml"
    params_file.write_text(yaml.safe_dump(p))
    good = scene_to_dict(_scene(collision, "good"))
    nan = dict(good, scene_id="nan", goal_position=[0.1, float("nan"), 0.2])
    folded = dict(good, scene_id="folded", q_start=[0.0, -np.pi / 2, np.pi, 0.0, 0.0, 0.0])
    scenes = tmp_path / "scenes.jsonl"
    scenes.write_text("\n".join(json.dumps(s) for s in (good, nan, folded)) + "\n")
    out = tmp_path / "results.jsonl"
    code = main(
        [
            "plan",
            str(scenes),
            "--checkpoint",
            str(d / "consistency-jerk.ckpt"),
            "--candidates",
            "4",
            "--device",
            "cpu",
            "--params",
            str(params_file),
            "--fallback",
            "rrtconnect",
            "--out",
            str(out),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2
    assert "'nan'" in err and "NaN" in err
    assert "'folded'" in err and "self" in err
    lines = [json.loads(x) for x in out.read_text().splitlines()]
    assert [x["scene_id"] for x in lines] == ["good"]
    keys = {
        "scene_id",
        "success",
        "success_strict",
        "trajectory",
        "dt",
        "position_error_m",
        "orientation_error_deg",
        "min_clearance_m",
        "manipulability",
        "n_valid_candidates",
        "inference_ms",
        "fallback_used",
    }
    assert keys <= set(lines[0])
    # unknown checkpoint, empty file: exit 2 with one clear line
    assert (
        main(
            [
                "plan",
                str(scenes),
                "--checkpoint",
                str(tmp_path / "x.ckpt"),
                "--params",
                str(params_file),
                "--out",
                str(out),
            ]
        )
        == 2
    )
    assert "checkpoint not found" in capsys.readouterr().err
    empty = tmp_path / "empty.jsonl"
    empty.write_text("")
    assert main(["plan", str(empty), "--params", str(params_file), "--out", str(out)]) == 2
    assert "empty" in capsys.readouterr().err
    png = tmp_path / "scene.png"
    assert (
        main(
            [
                "show",
                str(scenes),
                str(out),
                "--params",
                str(params_file),
                "--out",
                str(png),
            ]
        )
        == 0
    )
    assert png.stat().st_size > 1000


@pytest.mark.slow
def test_mlflow_pyfunc_planner_round_trip(ckpts, collision, tmp_path, monkeypatch):
    import mlflow
    import pandas as pd
    import yaml

    from hatraj.tracking.pyfunc import log_planner_model

    d, p = ckpts
    params_file = tmp_path / "params.yaml"
    params_file.write_text(yaml.safe_dump(p))
    mlflow.set_tracking_uri(f"sqlite:///{tmp_path / 'mlflow.db'}")
    mlflow.set_experiment("test")
    scene = scene_to_dict(_scene(collision))
    with mlflow.start_run():
        info = log_planner_model(
            d / "consistency-jerk.ckpt",
            params_file,
            4,
            scene,
            registered_model_name="hatraj-planner-test",
            work_dir=tmp_path,
        )
    model = mlflow.pyfunc.load_model(info.model_uri)
    bad = dict(scene, scene_id="bad", goal_rotation=[[2, 0, 0], [0, 1, 0], [0, 0, 1]])
    out = model.predict(pd.DataFrame({"scene": [json.dumps(scene), json.dumps(bad)]}))
    good, err = (json.loads(x) for x in out["result"])
    assert good["scene_id"] == "demo" and "success_strict" in good
    assert "proper rotation" in err["error"]
    assert mlflow.pyfunc.load_model("models:/hatraj-planner-test/1") is not None


def test_start_inside_the_margin_is_planned_from_and_a_colliding_start_is_named(ckpts, collision):
    from tests.robot.test_mesh_check import _obstacle_at_distance

    d, p = ckpts
    planner = Planner.load(d / "consistency-jerk.ckpt", device="cpu", params=p)
    scene = _scene(collision, "margin")
    near = _obstacle_at_distance(collision, scene.q_start, 0.5 * collision.cfg.clearance)
    margin = Scene(
        "margin",
        scene.q_start,
        scene.goal_position,
        scene.goal_rotation,
        np.concatenate([scene.capsules, near]),
        ["torso", "cup"],
    )
    warnings = planner.check_scene(margin)
    assert len(warnings) == 1 and "inside the 10 mm clearance" in warnings[0]
    r = planner.plan(margin, n_candidates=4, seed=0)
    assert r.warnings[:1] == warnings
    folded = Scene(
        "folded",
        np.array([0.0, -np.pi / 2, np.pi, 0.0, 0.0, 0.0]),
        scene.goal_position,
        scene.goal_rotation,
        scene.capsules,
        ["torso"],
    )
    with pytest.raises(SceneError, match=r"in collision \(self: \w+\|\w+, ") as e:
        planner.check_scene(folded)
    assert "'folded'" in str(e.value)
    # the URDF's limits (ur5_robot.urdf: +-2 pi, the elbow +-pi): a base turned on past pi
    # is a valid start, an elbow past pi is refused naming the joint and its limits
    past_pi = dataclasses.replace(scene, scene_id="past-pi", q_start=scene.q_start.copy())
    past_pi.q_start[0] += 2 * np.pi if past_pi.q_start[0] < 0 else -2 * np.pi
    planner.check_scene(past_pi)
    elbow = dataclasses.replace(scene, scene_id="elbow", q_start=scene.q_start.copy())
    elbow.q_start[2] = collision.upper[2] + 0.05
    with pytest.raises(SceneError, match=r"outside the joint limits .*elbow_joint = ") as e:
        planner.check_scene(elbow)
    assert "'elbow'" in str(e.value)


def test_evaluation_python_api_and_cli_give_the_same_plan(ckpts, collision, tmp_path):
    """The evaluate stage's learned rows, ``Planner.plan`` and ``hatraj plan`` are one code
    path: the same scene, seed and checkpoint give the same selected plan."""
    import yaml

    from hatraj.evaluation.evaluate import run_learned

    d, p = ckpts
    p = _with_planner(p, line_candidate=False)  # the evaluate rows sample candidates only
    ckpt = d / "consistency-jerk.ckpt"
    planner = Planner.load(ckpt, device="cpu", params=p)
    scene = _scene(collision, "same")
    row = run_learned("consistency_jerk", planner, "consistency", [scene])[0]
    api = planner.plan(scene)
    params_file = tmp_path / "params.yaml"
    params_file.write_text(yaml.safe_dump(p))
    (tmp_path / "scene.json").write_text(json.dumps(scene_to_dict(scene)))
    out = tmp_path / "results.jsonl"
    args = ["plan", str(tmp_path / "scene.json"), "--checkpoint", str(ckpt), "--device", "cpu"]
    code = main([*args, "--params", str(params_file), "--out", str(out)])
    assert code == (0 if api.success_strict else 1)  # 1: a scene got no valid motion
    cli = json.loads(out.read_text().splitlines()[0])
    assert row["success_paper"] == api.success == cli["success"]
    assert row["success_strict"] == api.success_strict == cli["success_strict"]
    crit = "strict" if api.success_strict else "paper"
    np.testing.assert_allclose(
        [row[f"position_error_{crit}"], row[f"manipulability_{crit}"]],
        [cli["position_error_m"], cli["manipulability"]],
        equal_nan=True,
    )
    full = planner.plan(scene, full_check=True).selection
    valid = full.jerk[full.strict]
    if valid.size:  # the paper-rule statistic: the median over every valid candidate
        assert row["valid_joint_jerk_median"] == pytest.approx(float(np.median(valid)))
    else:
        assert np.isnan(row["valid_joint_jerk_median"])
    if api.trajectory is None:
        assert cli["trajectory"] is None
    else:
        np.testing.assert_allclose(np.asarray(cli["trajectory"]), api.trajectory, atol=1e-12)


def test_a_checkpoint_from_before_a_collision_key_loads_with_its_trained_value(ckpts, tmp_path):
    """collision.fit_cuts was added after format 2: older checkpoints get the cuts they were
    fitted with (the then hard-coded quantiles), new ones carry their own."""
    import torch

    d, p = ckpts
    ck = torch.load(d / "consistency-jerk.ckpt", map_location="cpu", weights_only=True)
    assert "fit_cuts" in ck["hyper_parameters"]["collision"]  # new checkpoints store it
    del ck["hyper_parameters"]["collision"]["fit_cuts"]
    old = tmp_path / "old.ckpt"
    torch.save(ck, old)
    planner = Planner.load(old, "cpu", p)
    assert planner.collision.cfg.fit_cuts == (0.2, 0.35, 0.5, 0.65, 0.8)


def test_a_failed_plan_carries_no_trajectory_but_the_reason(ckpts, collision, tmp_path, capsys):
    """No strictly valid candidate: ``trajectory`` is None in the API and the CLI line (the
    best paper-criterion candidate, if any, is ``rejected_trajectory``), ``failure`` names
    the check, and ``hatraj plan`` counts the scene as failed and exits 1. A goal inside an
    obstacle fails at the IK, naming the pair that blocks it."""
    import yaml

    d, p = ckpts
    planner = Planner.load(d / "consistency-jerk.ckpt", device="cpu", params=p)
    from tests.planner.test_refinement import _blocked_line

    scene, start, end = _blocked_line(collision)  # the straight line hits a cup midway
    assert not collision.is_segment_valid(start, end, scene.capsules)
    one_goal = dataclasses.replace(planner.planner_cfg, goal_alternatives=0)  # (another
    # IK branch plans it: test_other_goals_plan_where_the_best_goal_is_boxed_in)
    r = planner.plan(
        scene, n_candidates=1, seed=1, refine=False, fallback="none", deadline_ms=0,
        anytime_cfg=one_goal,
    )  # fmt: skip
    assert not r.success_strict and r.trajectory is None
    assert r.failure.startswith("no candidate"), r.failure
    if r.rejected_trajectory is not None:
        verdict = collision.trajectories_verdict(r.rejected_trajectory[None], scene.capsules)
        assert verdict[0] >= 0
    j = r.to_json()
    assert j["trajectory"] is None and j["failure"] == r.failure
    # the goal inside an obstacle: IK fails with the blocking pair
    fk = forward_kinematics(collision.chain, end)
    inside = np.array([[*fk.ee_pos, *(fk.ee_pos + 0.01), 0.1]])
    s2 = Scene("inside", start.copy(), fk.ee_pos, fk.ee_rot, inside, ["ball"])
    assert collision.is_valid(start, inside)
    r2 = planner.plan(s2, n_candidates=2, seed=1)
    assert r2.trajectory is None and "IK found no valid goal" in r2.failure
    assert "obstacle 0" in r2.failure, r2.failure
    params_file = tmp_path / "params.yaml"
    params_file.write_text(yaml.safe_dump(p))
    (tmp_path / "s.jsonl").write_text(json.dumps(scene_to_dict(s2)) + "\n")
    out = tmp_path / "r.jsonl"
    argv = ["plan", str(tmp_path / "s.jsonl"), "--checkpoint", str(d / "consistency-jerk.ckpt")]
    assert main([*argv, "--device", "cpu", "--params", str(params_file), "--out", str(out)]) == 1
    cap = capsys.readouterr()
    assert "0 scene(s) planned, 1 failed, 0 rejected" in cap.out
    assert "'inside' failed: IK found no valid goal" in cap.err
    assert json.loads(out.read_text())["trajectory"] is None


def test_a_plan_carries_its_motion_within_the_limits(ckpts, collision, tmp_path):
    """``Planner.plan`` times the selected trajectory: within the velocity, acceleration and
    jerk limits, at rest at both ends, from the exact start, at the asked controller rate;
    its positions pass the strict check; the CLI line carries the same motion."""
    import yaml

    d, p = ckpts
    planner = Planner.load(d / "consistency-jerk.ckpt", device="cpu", params=p)
    scene = _scene(collision, "timed")
    r = planner.plan(scene, n_candidates=4, seed=1, fallback="rrtconnect", rate_hz=500.0)
    assert r.success_strict and r.motion is not None
    m = r.motion
    assert m.rate_hz == 500.0 and np.allclose(np.diff(m.time_from_start), 0.002)
    assert all(v <= 1.0 + 1e-9 for v in m.peak_ratios().values()), m.peak_ratios()
    np.testing.assert_array_equal(m.positions[0], scene.q_start)
    assert not m.velocities[[0, -1]].any() and not m.accelerations[[0, -1]].any()
    assert collision.trajectories_verdict(m.positions[None], scene.capsules)[0] == -1
    assert "time_law" in r.timing_ms
    params_file = tmp_path / "params.yaml"
    params_file.write_text(yaml.safe_dump(p))
    (tmp_path / "s.json").write_text(json.dumps(scene_to_dict(scene)))
    out = tmp_path / "r.jsonl"
    argv = ["plan", str(tmp_path / "s.json"), "--checkpoint", str(d / "consistency-jerk.ckpt")]
    argv += ["--device", "cpu", "--params", str(params_file), "--out", str(out)]
    assert main([*argv, "--fallback", "rrtconnect", "--rate", "500"]) == 0
    cli = json.loads(out.read_text())["motion"]  # (the fallback's OMPL draws differ per call)
    assert cli["rate_hz"] == 500.0 and np.allclose(np.diff(cli["time_from_start"]), 0.002)
    np.testing.assert_array_equal(cli["positions"][0], scene.q_start)
    assert cli["limits"]["velocity"] == list(p["execution"]["velocity_limits"])
    v = np.abs(np.asarray(cli["velocities"])) / np.asarray(cli["limits"]["velocity"])
    assert v.max() <= 1.0 + 1e-9


def _with_planner(p, **kw):
    return {**p, "planner": {**p["planner"], **kw}}


def test_a_tiny_deadline_returns_within_one_bounded_step_with_the_reason(ckpts, collision):
    """``deadline_ms`` is tested before each bounded step: a 1 ms deadline stops after the IK
    goal, before any sampling, and says so; a longer one still returns within a bounded
    overrun, with a plan or the deadline as the reason."""
    import time

    d, p = ckpts
    planner = Planner.load(d / "consistency-jerk.ckpt", device="cpu", params=p)
    from tests.planner.test_refinement import _blocked_line

    scene = _blocked_line(collision)[0]
    planner.plan(scene, n_candidates=8, seed=1)  # warm-up (compiled checks, first call)
    t = time.perf_counter()
    r = planner.plan(scene, n_candidates=8, seed=1, deadline_ms=1.0)
    wall = 1e3 * (time.perf_counter() - t)
    assert r.trajectory is None and "deadline of 1 ms" in r.failure, r.failure
    assert "before any candidate" in r.failure and r.timing_ms["sampling"] == 0.0
    # the IK goal is the one step past it; bounds relative to the call's own stage times,
    # so that they hold on a loaded machine too (every stage slows down alike)
    assert wall < 1.0 + r.timing_ms["ik"] + 50.0
    t = time.perf_counter()
    r = planner.plan(scene, n_candidates=64, seed=1, deadline_ms=40.0)
    wall = 1e3 * (time.perf_counter() - t)
    assert r.success_strict or "deadline" in r.failure
    stages = ("ik", "sampling", "checks", "refinement", "fallback", "time_law")
    assert wall < 40.0 + max(r.timing_ms[k] for k in stages) + 100.0  # one stage's overrun


def test_anytime_search_equals_the_exhaustive_selection_when_it_has_the_time(ckpts, collision):
    """With a generous deadline and its first batch the whole budget, the anytime call
    selects exactly what the paper's exhaustive call (every candidate, no fallback) does;
    with a small first batch its early-exit choice is the exhaustive choice over the
    candidates it sampled (``full_check`` raises otherwise)."""
    d, p = ckpts
    whole = Planner.load(  # the learned candidates only: the exhaustive call has no line
        d / "consistency-jerk.ckpt",
        device="cpu",
        params=_with_planner(p, first_candidates=8, line_candidate=False),
    )
    scene = _scene(collision, "anytime")
    a = whole.plan(scene, n_candidates=8, seed=3, deadline_ms=1e6, fallback="none")
    b = whole.plan(scene, n_candidates=8, seed=3, anytime=False)
    assert a.success_strict == b.success_strict and a.failure == b.failure
    if b.trajectory is not None:
        np.testing.assert_array_equal(a.trajectory, b.trajectory)
    small = Planner.load(
        d / "consistency-jerk.ckpt",
        device="cpu",
        params=_with_planner(p, first_candidates=2, line_candidate=False),
    )
    r = small.plan(scene, n_candidates=8, seed=3, deadline_ms=1e6, full_check=True)
    assert r.selection.n in (2, 8) or r.fallback_used
    with pytest.raises(ValueError, match="deadline_ms"):
        small.plan(scene, deadline_ms=-5.0)
    with pytest.raises(ValueError, match="fallback"):
        small.plan(scene, fallback="prm")


def test_the_fallback_is_planned_within_the_deadline_and_smoothed(ckpts, collision):
    """Where no sampled candidate passes, RRTConnect to the IK goal runs inside the call;
    its smoothest strictly valid version (a sine-mode projection, or the path) is returned
    and timed, with the stage's time."""
    d, p = ckpts
    planner = Planner.load(
        d / "consistency-jerk.ckpt",
        device="cpu",
        params=_with_planner(p, order=["fallback"], fallback="rrtconnect"),
    )
    from tests.planner.test_refinement import _blocked_line

    scene = _blocked_line(collision)[0]
    r = planner.plan(scene, n_candidates=1, seed=1, refine=False, deadline_ms=5000.0)
    assert r.success_strict and r.fallback_used and r.sampler == "rrtconnect"
    assert r.timing_ms["fallback"] > 0 and r.motion is not None
    assert collision.trajectories_verdict(r.trajectory[None], scene.capsules)[0] == -1
    assert r.timing_ms["total"] == pytest.approx(
        sum(
            r.timing_ms[k]
            for k in ("ik", "sampling", "checks", "refinement", "fallback", "time_law")
        )
    )


def test_a_start_3_mm_from_the_table_is_planned_out_of(ckpts, collision):
    """A start collision-free but 3 mm (on the meshes) from the table: the start check
    warns with the pair, and the call returns a strictly valid motion that leaves the margin
    without closing in (the candidates, or the fallback after a straight way out)."""
    from hatraj.robot.boundary import config_near

    d, p = ckpts
    planner = Planner.load(d / "consistency-jerk.ckpt", device="cpu", params=p)
    rng = np.random.default_rng(3)
    q = config_near(collision, None, "table", 0.003, rng)
    goal = forward_kinematics(collision.chain, UP + np.array([0.4, 0.3, -0.5, 0.2, 0.3, 0.1]))
    far = np.array([[3.0, 3.0, 0.0, 3.0, 3.0, 0.5, 0.1]])
    scene = Scene("near-table", q, goal.ee_pos, goal.ee_rot, far, ["far"])
    warnings = planner.check_scene(scene)
    assert len(warnings) == 1 and "|table" in warnings[0] and "3.0 mm" in warnings[0]
    r = planner.plan(scene, n_candidates=4, seed=0, deadline_ms=0.0)
    assert r.success_strict and r.motion is not None, r.failure
    assert collision.trajectories_verdict(r.trajectory[None], far)[0] == -1
    assert collision.trajectories_verdict(r.motion.positions[None], far)[0] == -1
    only = planner.plan(scene, n_candidates=1, sampler="rrtconnect", seed=0, deadline_ms=0.0)
    assert only.success_strict and only.fallback_used, only.failure


def test_the_escape_step_samples_from_the_way_out_of_a_start_in_the_margin(ckpts, collision):
    """``escape``: a start 3 mm from the table (the first batch left out here): the learned
    candidates are sampled from the end of the straight way out the fallback would take,
    and the plan is that way out, then a learned path (``T`` waypoints, the start exact,
    strictly valid); no RRTConnect. A strictly valid start: the step does nothing."""
    import zlib

    from hatraj.robot.boundary import config_near
    from hatraj.robot.escape import margin_escape

    d, p = ckpts
    params = _with_planner(p, order=["escape"], fallback="none")
    planner = Planner.load(d / "consistency-jerk.ckpt", device="cpu", params=params)
    box = collision.box(np.pi)  # drawn as the data's starts are
    q = config_near(collision, None, "table", 0.003, np.random.default_rng(3), box=box)
    goal = forward_kinematics(collision.chain, UP + np.array([0.4, 0.3, -0.5, 0.2, 0.3, 0.1]))
    far = np.array([[3.0, 3.0, 0.0, 3.0, 3.0, 0.5, 0.1]])
    scene = Scene("near-table", q, goal.ee_pos, goal.ee_rot, far, ["far"])
    planner._sample_and_check = lambda *a, **k: None  # no first batch
    planner._line_stage = lambda *a, **k: None
    r = planner.plan(scene, n_candidates=4, seed=0, deadline_ms=0.0)
    assert r.success_strict and not r.fallback_used and r.motion is not None, r.failure
    cfg = planner.planner_cfg
    way = margin_escape(collision, q, far, cfg.escape_steps, cfg.escape_directions,
                        np.random.default_rng([0, zlib.crc32(b"near-table")]))  # fmt: skip
    assert way is not None and len(way) == 2
    assert r.trajectory.shape == (planner.diffusion.horizon, 6)
    np.testing.assert_array_equal(r.trajectory[0], q)
    np.testing.assert_array_equal(r.trajectory[1], way[1])
    assert collision.trajectories_verdict(r.trajectory[None], far)[0] == -1
    assert collision.trajectories_verdict(r.motion.positions[None], far)[0] == -1
    clear = Scene("clear", UP.copy(), goal.ee_pos, goal.ee_rot, far, ["far"])
    assert collision.is_valid(clear.q_start, far)
    none = planner.plan(clear, n_candidates=4, seed=0, deadline_ms=0.0)
    assert none.selection.n == 0 and not none.success_strict


def test_a_motion_the_time_law_rejects_falls_through_to_the_next_candidate(
    ckpts, collision, request
):
    """The selected candidate's motion is rejected (constructed: the time law refuses the
    first one it is given): the call goes on to the next strictly valid candidate (or the
    fallback) instead of failing, and says so in a warning."""
    d, p = ckpts
    planner = Planner.load(d / "consistency-jerk.ckpt", device="cpu", params=p)
    scene = _scene(collision, "rejected")
    opts = {"n_candidates": 4, "seed": 2, "fallback": "rrtconnect", "deadline_ms": 0.0}
    first = planner.plan(scene, **opts)
    assert first.success_strict
    seen = request.getfixturevalue("time_law_refusing_first")  # from here on
    r = planner.plan(scene, **opts)
    assert r.success_strict and r.motion is not None, r.failure
    assert len(seen) >= 2 and not np.array_equal(r.trajectory, seen[0])
    np.testing.assert_array_equal(seen[0], first.trajectory)
    assert any("rejected by the time law" in w for w in r.warnings)


def test_the_joint_line_joins_the_first_batch_and_is_chosen_where_valid(ckpts, collision):
    """``planner.line_candidate``: the straight joint line start -> IK goal is checked with
    the first batch; being the smoothest, it is the plan wherever it passes; without it the
    plan is a sampled candidate."""
    d, p = ckpts
    scene = _scene(collision, "line")
    on = Planner.load(d / "consistency-jerk.ckpt", device="cpu", params=p)
    r = on.plan(scene, n_candidates=4, seed=0, fallback="none", full_check=True)
    line = np.linspace(scene.q_start, r.q_goal, r.trajectory.shape[0])
    assert collision.trajectories_verdict(line[None], scene.capsules)[0] == -1
    np.testing.assert_allclose(r.trajectory, line, atol=1e-6)
    assert r.selection.n == 5  # the line and the 4 sampled
    off = Planner.load(
        d / "consistency-jerk.ckpt", device="cpu", params=_with_planner(p, line_candidate=False)
    )
    r = off.plan(scene, n_candidates=4, seed=0, fallback="none", full_check=True)
    assert r.selection.n == 4


def test_other_goals_plan_where_the_best_goal_is_boxed_in(ckpts, collision):
    """The blocked scene of the failed-plan test: with ``planner.goal_alternatives`` the
    ``other_goals`` step aims a first batch at the IK's next solutions of the same pose,
    and the plan ends exactly on one of them; the fallback, too, plans to the goal set."""
    d, p = ckpts
    planner = Planner.load(d / "consistency-jerk.ckpt", device="cpu", params=p)
    from tests.planner.test_refinement import _blocked_line

    scene, _, _ = _blocked_line(collision)
    ik = planner.solve_goal_result(scene, 1)
    assert len(ik.solutions) >= 2
    kw = dict(n_candidates=1, seed=1, refine=False, fallback="none", deadline_ms=0)
    only = dataclasses.replace(planner.planner_cfg, goal_alternatives=0, order=("other_goals",))
    alt = dataclasses.replace(planner.planner_cfg, goal_alternatives=3, order=("other_goals",))
    assert not planner.plan(scene, anytime_cfg=only, **kw).success_strict
    r = planner.plan(scene, anytime_cfg=alt, **kw)
    assert r.success_strict
    assert not np.array_equal(r.q_goal, ik.q)
    assert any(np.array_equal(r.q_goal, s) for s in ik.solutions[1:4])
    np.testing.assert_array_equal(r.trajectory[-1], r.q_goal)
    np.testing.assert_array_equal(r.trajectory[0], scene.q_start)
    # RRTConnect alone to the goal set: its path ends on a member, bit-exact
    rr = planner.plan(scene, sampler="rrtconnect", seed=1, anytime_cfg=alt)
    assert rr.success_strict and rr.fallback_used
    assert any(np.array_equal(rr.trajectory[-1], s) for s in ik.solutions[:4])
    np.testing.assert_array_equal(rr.q_goal, rr.trajectory[-1])


def test_other_goals_sample_the_first_alternative_alone_and_the_rest_only_if_it_fails(
    ckpts, collision
):
    """``planner.goal_alternatives_first: 1``: the other_goals step checks the next IK
    solution's line, then samples its batch alone (one scene in the network call); the
    other alternatives are sampled together only where it does not plan; 0 samples every
    alternative in one call. Either way the plan ends on the first alternative, by rank,
    that plans."""
    d, p = ckpts
    planner = Planner.load(d / "consistency-jerk.ckpt", device="cpu", params=p)
    from tests.planner.test_refinement import _blocked_line

    scene, _, _ = _blocked_line(collision)
    ik = planner.solve_goal_result(scene, 1)
    alts = [q for q in ik.solutions if not np.array_equal(q, ik.q)][:3]
    assert len(alts) >= 2
    calls: list[list[int]] = []
    inner, ranked = planner._sample_stage, planner._alternatives
    order = list(range(len(alts)))

    def record(jobs, size, call, gen, clock):
        calls.append([next((k for k in range(len(alts)) if np.array_equal(j.q_goal,
                      alts[order[k]])), -1) for j in jobs])  # fmt: skip
        inner(jobs, size, call, gen, clock)

    planner._sample_stage = record
    planner._alternatives = lambda job, call: [alts[k] for k in order]
    kw = dict(n_candidates=1, seed=1, refine=False, fallback="none", deadline_ms=0)
    base = dataclasses.replace(planner.planner_cfg, goal_alternatives=3, order=("other_goals",))
    cfg = {f: dataclasses.replace(base, goal_alternatives_first=f) for f in (0, 1)}
    try:
        calls.clear()
        r = planner.plan(scene, anytime_cfg=cfg[0], **kw)
        assert r.success_strict and calls == [[-1], order]  # the best goal's, then all
        calls.clear()
        r = planner.plan(scene, anytime_cfg=cfg[1], **kw)
        assert r.success_strict
        planned = next(k for k in order if np.array_equal(r.q_goal, alts[k]))
        assert calls[0] == [-1] and calls[1:] in ([[0], [1, 2][: len(alts) - 1]], [[0]], [])
        assert (planned == 0) == (len(calls) <= 2)  # the rest sampled only where 0 fails
        if planned != 0:  # that one first: it plans alone, nothing else sampled
            order = [planned] + [k for k in order if k != planned]
            calls.clear()
            r = planner.plan(scene, anytime_cfg=cfg[1], **kw)
            assert r.success_strict and np.array_equal(r.q_goal, alts[order[0]])
            assert calls in ([[-1], [0]], [[-1]])
    finally:
        planner._sample_stage, planner._alternatives = inner, ranked
    np.testing.assert_array_equal(r.trajectory[-1], r.q_goal)


def test_more_candidates_are_sampled_in_rounds_that_the_deadline_can_stop(ckpts, collision):
    """``more_candidates`` samples the rest ``planner.round_size`` at a time, checking each
    round before the next (a scene stops at its first pass); a deadline reached after a
    round ends the step there instead of after one network call on the whole rest."""
    d, p = ckpts
    params = _with_planner(p, first_candidates=2, round_size=3, order=["more_candidates"])
    planner = Planner.load(d / "consistency-jerk.ckpt", device="cpu", params=params)
    from tests.planner.test_refinement import _blocked_line

    scene = _blocked_line(collision)[0]
    sizes: list[int] = []
    inner = planner._sample_stage

    def record(jobs, size, call, gen, clock, stop_after=None):
        sizes.append(size)
        inner(jobs, size, call, gen, clock)
        if stop_after is not None and len(sizes) == stop_after:
            clock.expired = lambda reserve_ms=0.0: True  # the deadline comes now

    kw = dict(n_candidates=11, seed=1, refine=False, fallback="none", deadline_ms=0.0)
    planner._sample_stage = record
    r = planner.plan(scene, **kw)
    assert sizes[0] == 2 and all(s <= 3 for s in sizes[1:])
    assert sum(sizes[1:]) == 9 or r.success_strict  # every round, or stopped at a pass
    if not r.success_strict:
        assert sizes[1:] == [3, 3, 3]
    sizes.clear()
    planner._sample_stage = lambda *a: record(*a, stop_after=2)
    planner.plan(scene, **kw)
    assert sizes == [2, 3]  # the first batch, one round, then the deadline


def test_no_refinement_is_started_that_could_not_finish_an_iteration(ckpts, collision):
    """An anytime call skips the refinement when the time left cannot hold one L-BFGS
    iteration at the planner's measured rates (an interrupted iteration is undone: it would
    only overrun the deadline); with time enough it refines, and the warm-up measures the
    rates."""
    d, p = ckpts
    params = _with_planner(p, first_candidates=2, order=["refine"])
    planner = Planner.load(d / "consistency-jerk.ckpt", device="cpu", params=params)
    from tests.planner.test_refinement import _blocked_line

    planner.warm_up()
    assert planner.refine_cost_ms(100, 4) > 0.0
    scene = _blocked_line(collision)[0]
    kw = dict(n_candidates=2, seed=1, fallback="none", deadline_ms=5000.0)
    planner._refine_rates = (1.0, 1.0)  # 1 s a candidate: never enough time
    r = planner.plan(scene, **kw)
    assert not r.success_strict and r.timing_ms["refinement"] == 0.0  # it was reached
    planner._refine_rates = (1e-9, 1e-9)
    r = planner.plan(scene, **kw)
    assert r.timing_ms["refinement"] > 0.0


# nominal-221238-00048 of `benchmarks/shifted_scenes.py --seed 221238`: the shoulder lift at
# 3.107 rad with the upper arm 11-16 mm above the table; every way up turns it past +pi
_BOXED = {
    "q_start": [1.5072680499405395, 3.106584961862974, 2.0768065161679434,
                0.9037904672947548, -1.1048251034872014, -2.5453241402008624],
    "goal_position": [0.2992425029986191, 0.02868177072188962, 0.29375909440369163],
    "goal_rotation": [[-0.07984476657662143, 0.05223032734686579, 0.9954379971427474],
                      [0.8330360085994915, -0.5449291830432579, 0.09541065896657416],
                      [0.5474265445034184, 0.836853737742174, 0.0]],
    "capsules": [[0.7345402812828254, 0.38956727344849895, -0.07151352241353837,
                  0.7345402812828254, 0.38956727344849895, 0.4942740557983061, 0.15],
                 [0.8188772323193797, 0.23054753036652234, 0.4442740557983061,
                  0.6638478188322116, 0.06362843093201861, 0.2490718652424649, 0.05],
                 [0.6638478188322116, 0.06362843093201861, 0.2490718652424649,
                  0.39878630271289384, 0.038222836618547036, 0.29375909440369163, 0.045]],
}  # fmt: skip


def test_a_start_boxed_in_at_pi_is_planned_past_it(ckpts, collision):
    """ur5_robot.urdf's limits are +-2 pi: from a start whose way out turns the shoulder past
    +pi, the fallback plans to the goal turned a full circle (``planner.goal_turns``), the
    same pose, and the motion is strictly valid within the URDF's limits."""
    d, p = ckpts
    scene = Scene(
        "boxed",
        np.array(_BOXED["q_start"]),
        np.array(_BOXED["goal_position"]),
        np.array(_BOXED["goal_rotation"]),
        np.array(_BOXED["capsules"]),
        ["torso", "upper_arm", "forearm"],
    )
    planner = Planner.load(d / "consistency-jerk.ckpt", device="cpu", params=p)
    assert planner.check_scene(scene) == []  # a valid start, outside the margin
    r = planner.plan(scene, n_candidates=4, sampler="rrtconnect", seed=0, deadline_ms=0.0)
    assert r.success_strict and r.motion is not None, r.failure
    assert r.trajectory[:, 1].max() > np.pi  # the shoulder turned on past pi
    lo, hi = collision.lower, collision.upper
    assert np.all((r.motion.positions >= lo) & (r.motion.positions <= hi))
    fk = forward_kinematics(collision.chain, r.trajectory[-1])
    assert np.linalg.norm(fk.ee_pos - scene.goal_position) < 0.05
