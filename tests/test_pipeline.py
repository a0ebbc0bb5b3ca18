"""A tiny `dvc repro` of the data stages in a temporary copy of the repository."""

import json
import os
import shutil
import subprocess
import sys

import pytest
import yaml

from hatraj.data.dataset import read_table
from tests.conftest import ROOT


@pytest.mark.slow
def test_tiny_dvc_repro_all_stages(tmp_path, params):
    repo = tmp_path / "repo"
    repo.mkdir()
    for name in ("src", "pipeline"):
        shutil.copytree(ROOT / name, repo / name, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "dvc.yaml", repo / "dvc.yaml")
    p = {k: v for k, v in params.items()}
    p["generate"] = dict(params["generate"], workers=2)
    (repo / "params.yaml").write_text(yaml.safe_dump(p, sort_keys=False))
    env = dict(os.environ)
    env["PATH"] = f"{os.path.dirname(sys.executable)}{os.pathsep}{env.get('PATH', '')}"
    env["MLFLOW_TRACKING_URI"] = f"sqlite:///{tmp_path / 'mlflow.db'}"
    env["PYTHONPATH"] = str(repo / "src")

    def run(*cmd):
        res = subprocess.run(cmd, cwd=repo, env=env, capture_output=True, text=True)
        assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
        return res

    run(sys.executable, "-m", "dvc", "init", "--no-scm", "-q")
    # the repository's own ignores (byte-code and numba caches written next to the sources
    # by a later stage are not a change of the code an earlier one depends on)
    shutil.copy(ROOT / ".dvcignore", repo / ".dvcignore")
    run(sys.executable, "-m", "dvc", "repro")
    metrics = json.loads((repo / "reports/metrics.json").read_text())
    for m in (
        "diffusion_jerk",
        "diffusion_nojerk",
        "consistency_jerk",
        "consistency_nojerk",
        "ik_line",
        "rrtconnect",
    ):
        for k in (
            "time_ms_mean",
            "success_paper",
            "success_strict",
            "pass_rate_strict",
            "joint_jerk_strict",
            "ee_jerk_strict",
            "ee_path_strict",
            "manipulability_strict",
            "min_clearance_strict",
            "exec_duration_s",  # the executed motion, one time law for every method
            "exec_velocity_ratio_max",
            "sim_max_error_rad_max",
        ):
            assert f"{m}.{k}" in metrics, f"{m}.{k}"
    assert "claims.diffusion_joint_jerk_reduction_pct_strict" in metrics
    # the jerk claim on the learned distribution, at 40 ms and at the executed timing
    for fam in ("diffusion", "consistency"):
        for k in ("candidate", "valid", "exec_candidate", "exec_valid"):
            for tail in ("smoother_scenes_pct", "scene_reduction_pct"):
                assert f"claims.{fam}_jerk_{k}_joint_jerk_{tail}" in metrics
        assert metrics[f"{fam}_jerk.exec_candidate_joint_jerk_median"] > 0
    # the follow stage's moving-human metrics, merged by evaluate
    dynamic = json.loads((repo / "reports/dynamic.json").read_text())
    for m in ("dynamic", "dynamic_plan_once", "dynamic_rrtconnect", "dynamic_monitored"):
        for k in ("success", "collisions", "min_separation_m", "replan_ms_p50", "replan_ms_p95"):
            assert metrics[f"{m}.{k}"] == dynamic[m][k], f"{m}.{k}"
    # the new-scene families: every call of the product planner side by side
    for fam in params["evaluate"]["shifted_families"]:
        assert metrics[f"shifted.{fam}.scenes"] == params["evaluate"]["shifted_scenes"]
        for c in ("learned_alone", "rrtconnect_alone", "default"):
            for k in ("success_strict", "success_strict_hard", "time_ms_median"):
                assert f"shifted.{fam}.{c}.{k}" in metrics, f"shifted.{fam}.{c}.{k}"
    tables = (repo / "reports/tables.md").read_text()
    assert "Table VII" in tables
    assert "Table I" in tables and "Table II" in tables and "Table III" in tables
    assert "Table V" in tables and "Table VI" in tables and "The paper's jerk claim" in tables
    for f in ("scene", "noise_injection", "diffusion_chain", "consistency_steps", "comparison"):
        assert (repo / f"reports/figures/{f}.png").stat().st_size > 1000
    for f in ("diffusion-jerk", "diffusion-nojerk", "consistency-jerk", "consistency-nojerk"):
        assert (repo / f"models/{f}.ckpt").is_file()
    viewers = sorted((repo / "reports/viewer").glob("*.html"))
    assert len(viewers) == params["viewer"]["scenes"]
    assert "hatraj-data" in viewers[0].read_text()
    curve = (repo / "reports/success_vs_candidates.csv").read_text().splitlines()
    assert curve[0].startswith("candidates,") and "consistency_jerk" in curve[0]
    counts = [int(line.split(",")[0]) for line in curve[1:]]
    assert counts == sorted(params["evaluate"]["success_at"])
    gen = json.loads((repo / "reports/generate.json").read_text())
    split = json.loads((repo / "reports/split.json").read_text())
    assert gen["scenes"] == params["generate"]["n_scenes"]
    assert split["train"] == params["split"]["train"]
    for name in ("train", "val", "test"):
        assert len(read_table(repo / f"data/splits/{name}.parquet")) == params["split"][name]
    # nothing to do the second time
    res = run(sys.executable, "-m", "dvc", "status")
    assert "up to date" in res.stdout, res.stdout
    # a bigger split than the data is a clear error
    p["split"]["train"] = 10_000
    (repo / "params.yaml").write_text(yaml.safe_dump(p, sort_keys=False))
    res = subprocess.run(
        [sys.executable, "-m", "dvc", "repro", "split"],
        cwd=repo,
        env=env,
        capture_output=True,
        text=True,
    )
    assert res.returncode != 0 and "split.train=10000" in res.stdout + res.stderr
