import math

import numpy as np
import pytest

from hatraj.data.metrics import (
    ee_jerk_ms,
    ee_path_length,
    final_pose_errors,
    joint_jerk_ms,
    mean_squared_jerk,
    select_best,
)
from hatraj.data.scene import Scene
from hatraj.evaluation.evaluate import (
    paired_reduction,
    relative_claims,
    smoother_share,
    summarize,
)
from hatraj.planner.selection import check_and_select
from hatraj.robot.kinematics import forward_kinematics


def test_jerk_metrics_on_known_trajectories(robot):
    dt = 0.04
    t = np.arange(10) * dt
    quad = np.tile((0.3 * t**2)[:, None], (1, 6))[None]
    assert joint_jerk_ms(quad, dt)[0] == pytest.approx(0.0, abs=1e-6)
    cub = np.tile((0.5 * t**3)[:, None], (1, 6))[None]  # d3q/dt3 = 3 rad/s^3 per joint
    assert joint_jerk_ms(cub, dt)[0] == pytest.approx(6 * 3.0**2)
    assert mean_squared_jerk(cub[..., :1], dt)[0] == pytest.approx(9.0)
    still = np.zeros((1, 10, 6))
    assert ee_jerk_ms(robot.chain, still, dt)[0] == pytest.approx(0.0, abs=1e-12)
    assert ee_path_length(robot.chain, still)[0] == pytest.approx(0.0, abs=1e-12)


def test_ee_path_length_of_a_base_rotation(robot):
    q = np.zeros((1, 50, 6))
    q[0, :, 1] = -np.pi / 2
    q[0, :, 0] = np.linspace(0.0, np.pi / 2, 50)  # EE sweeps a quarter circle about z
    p = forward_kinematics(robot.chain, q[0, 0]).ee_pos
    radius = np.linalg.norm(p[:2])
    L = ee_path_length(robot.chain, q)[0]
    assert pytest.approx(radius * np.pi / 2, rel=1e-3) == L


def test_final_pose_errors(robot):
    q = np.zeros((2, 5, 6))
    q[1, -1, 0] = 0.1
    fk = forward_kinematics(robot.chain, q[0, -1])
    pe, ae = final_pose_errors(robot.chain, q, fk.ee_pos, fk.ee_rot)
    assert pe[0] == pytest.approx(0.0, abs=1e-12) and ae[0] == pytest.approx(0.0, abs=1e-6)
    assert ae[1] == pytest.approx(0.1, abs=1e-9) and pe[1] > 0


def test_select_best_picks_max_manipulability_passing_candidate():
    assert select_best([True, False, True], [0.1, 0.9, 0.3]) == 2
    assert select_best([False, False], [0.1, 0.2]) == -1


def _scene(collision):
    q0 = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
    q1 = q0 + np.array([0.5, 0.2, -0.3, 0.1, 0.2, 0.0])
    fk = forward_kinematics(collision.chain, q1)
    scene = Scene("s", q0, fk.ee_pos, fk.ee_rot, np.array([[2.0, 2, 2, 2, 2, 2.1, 0.1]]), ["far"])
    return scene, q0, q1


def test_check_and_select_and_failed_scene_summary(collision, params):
    from hatraj.core.config import EvaluateConfig, from_params

    cfg = from_params(EvaluateConfig, params["evaluate"], "evaluate")
    scene, q0, q1 = _scene(collision)
    line = q0 + np.linspace(0, 1, 16)[:, None] * (q1 - q0)
    wrong_start = line.copy()
    wrong_start[0] += 0.01
    off_goal = line.copy()
    off_goal[-1, 0] += 0.5
    cands = np.stack([line, wrong_start, off_goal])
    args = (collision, scene.q_start, scene.goal_position, scene.goal_rotation, scene.capsules)
    res = check_and_select(*args, cands, cfg, 0.04, full=True)
    assert res.paper.tolist() == [True, True, False]
    assert res.strict.tolist() == [True, False, False]
    assert res.best_strict == 0
    # early exit: the same selection, having checked only up to it
    fast = check_and_select(*args, cands, cfg, 0.04)
    assert fast.best_strict == res.best_strict and fast.best_paper == res.best_paper
    # a scene with no passing candidate is a failure, not a crash or a NaN
    res = check_and_select(*args, off_goal[None], cfg, 0.04)
    assert res.best_paper == -1 and res.best_strict == -1
    empty = check_and_select(*args, np.zeros((0, 16, 6)), cfg, 0.04)
    assert empty.best_strict == -1
    rows = [
        {
            "time_ms": 5.0,
            "n_candidates": 1,
            "n_pass_paper": 0,
            "n_pass_strict": 0,
            "success_paper": False,
            "success_strict": False,
            **{
                f"{k}_{c}": math.nan
                for k in ("manipulability", "joint_jerk", "ee_jerk", "ee_path", "min_clearance")
                for c in ("paper", "strict")
            },
        }
    ]
    s = summarize(rows)
    assert s["success_strict"] == 0.0 and s["joint_jerk_strict"] is None
    claims = relative_claims({"diffusion_jerk": s, "diffusion_nojerk": s})
    assert claims["diffusion_joint_jerk_reduction_pct_strict"] is None


def test_jerk_claims_paired_and_median() -> None:
    """Medians and the paired share resist one rough scene; ratios of means do not."""

    def row(method: str, sid: str, jerk: float) -> dict:
        r = {
            "method": method,
            "scene_id": sid,
            "time_ms": 1.0,
            "n_candidates": 1,
            "n_pass_paper": 1,
            "n_pass_strict": 1,
            "success_paper": True,
            "success_strict": True,
        }
        for c in ("paper", "strict"):
            for k in ("manipulability", "ee_jerk", "ee_path", "min_clearance"):
                r[f"{k}_{c}"] = 1.0
            r[f"joint_jerk_{c}"] = jerk
        return r

    # jerk variant smoother on 3 of 4 scenes, but one scene is 100x rougher
    a = [row("consistency_jerk", s, j) for s, j in zip("abcd", (1.0, 1.0, 1.0, 1000.0))]
    b = [row("consistency_nojerk", s, j) for s, j in zip("abcd", (2.0, 2.0, 2.0, 10.0))]
    b.append(row("consistency_nojerk", "e", 0.0))  # not solved by the other: not paired
    rows = a + b
    summary = {
        m: summarize([r for r in rows if r["method"] == m])
        for m in ("consistency_jerk", "consistency_nojerk")
    }
    assert summary["consistency_jerk"]["joint_jerk_median_strict"] == 1.0
    claims = relative_claims(summary, rows)
    assert claims["consistency_joint_jerk_reduction_pct_strict"] < 0  # the mean says rougher
    assert claims["consistency_joint_jerk_median_reduction_pct_strict"] == 50.0
    assert claims["consistency_jerk_joint_jerk_smoother_scenes_pct_strict"] == 75.0
    assert smoother_share(rows, "consistency_jerk", "missing", "joint_jerk_strict") is None
    # the candidates' paired claim: absent without the per-scene candidate medians
    assert claims["consistency_jerk_candidate_joint_jerk_smoother_scenes_pct"] is None
    for r in rows:
        r["candidate_joint_jerk_median"] = 10 * r["joint_jerk_strict"]
    claims = relative_claims(summary, rows)
    assert claims["consistency_jerk_candidate_joint_jerk_smoother_scenes_pct"] == 75.0
    assert claims["consistency_jerk_valid_joint_jerk_smoother_scenes_pct"] is None
    for r in rows:
        r["valid_joint_jerk_median"] = -r["joint_jerk_strict"]  # reversed order
    claims = relative_claims(summary, rows)
    assert claims["consistency_jerk_valid_joint_jerk_smoother_scenes_pct"] == 25.0
    # at the executed timing, with the per-scene median reduction beside the share
    assert claims["consistency_jerk_exec_candidate_joint_jerk_smoother_scenes_pct"] is None
    for r in rows:
        r["exec_candidate_joint_jerk_median"] = r["joint_jerk_strict"]
    claims = relative_claims(summary, rows)
    assert claims["consistency_jerk_exec_candidate_joint_jerk_smoother_scenes_pct"] == 75.0
    # per scene: 1 - a/b = 0.5, 0.5, 0.5, -99 -> median 50 % (the rough scene cannot decide)
    assert claims["consistency_jerk_exec_candidate_joint_jerk_scene_reduction_pct"] == 50.0
    assert paired_reduction(rows, "consistency_jerk", "missing", "joint_jerk_strict") is None


def test_executed_joint_jerk_times_each_path_within_the_limits(collision) -> None:
    """A path's jerk at the executed timing: finite and positive for a real motion, the
    same for the same path, each path timed on its own; a batch is required."""
    from hatraj.core.config import ExecutionConfig, from_params, load_params
    from hatraj.evaluation.executed import executed_joint_jerk

    cfg = from_params(ExecutionConfig, load_params()["execution"], "execution")
    s = np.linspace(0.0, 1.0, 16)[:, None]
    q0 = np.array([0.0, -1.5, 1.0, -1.0, -1.5, 0.0])
    short = q0 + s * np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.0])
    bent = short + np.sin(np.pi * s) * np.array([0.0, 0.2, -0.3, 0.0, 0.0, 0.0])
    out = executed_joint_jerk(np.stack([short, short, bent]), cfg)
    assert np.isfinite(out).all() and (out > 0).all()
    assert out[0] == out[1] and out[2] != out[0]
    with pytest.raises(ValueError, match="batch, horizon, 6"):
        executed_joint_jerk(short, cfg)
