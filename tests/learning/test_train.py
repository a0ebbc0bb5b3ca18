"""Training runs: the epoch-seeded shuffle and resuming a killed run (weights, MLflow run)."""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
import textwrap

import pytest
import torch

from hatraj.core.config import check_params
from hatraj.learning.datamodule import EpochShuffle
from hatraj.learning.train import fingerprint, resume_point, train_fingerprint

RUN = textwrap.dedent(
    """
    import json, os, signal, sys
    from pathlib import Path
    from hatraj.core.config import check_params
    from hatraj.learning.train import resume_point, train_diffusion, train_fingerprint
    from hatraj.tracking.runs import mlflow_logger

    params = json.loads(Path(sys.argv[1]).read_text())
    splits, out, work, kill_at = sys.argv[2], sys.argv[3], sys.argv[4], int(sys.argv[5])
    if kill_at >= 0:  # SIGKILL in the middle of an epoch, before optimizer step kill_at
        from hatraj.learning.ddpm import DiffusionModel

        step = DiffusionModel.training_step

        def killing_step(self, batch, i):
            if self.global_step == kill_at:
                os.kill(os.getpid(), signal.SIGKILL)
            return step(self, batch, i)

        DiffusionModel.training_step = killing_step
    logger = None
    if os.environ.get("MLFLOW_TRACKING_URI"):
        _, run_id = resume_point(work, train_fingerprint(check_params(params), "jerk", splits))
        logger = mlflow_logger("train", "jerk", run_id=run_id)
    report = train_diffusion(check_params(params), "jerk", splits, out, work, logger)
    Path(out).with_suffix(".curve.json").write_text(json.dumps(report["loss_curve"]))
    if logger is not None:
        logger.finalize("success")
    """
)


def test_epoch_shuffle_is_a_permutation_fixed_by_seed_and_epoch():
    s = EpochShuffle(50, seed=3)
    first = list(s)
    assert sorted(first) == list(range(50))
    s.set_epoch(1)
    second = list(s)
    assert second != first
    again = EpochShuffle(50, seed=3)
    again.set_epoch(1)
    assert list(again) == second  # a fresh sampler (a resumed run) sees the same order
    assert list(EpochShuffle(50, seed=4)) != first


def test_fingerprint_changes_with_config_and_file_content(tmp_path):
    f = tmp_path / "a.parquet"
    f.write_bytes(b"one")
    fp = fingerprint({"lr": 1e-3}, [f])
    assert fingerprint({"lr": 1e-3}, [f]) == fp
    assert fingerprint({"lr": 2e-3}, [f]) != fp
    f.write_bytes(b"two")
    assert fingerprint({"lr": 1e-3}, [f]) != fp


def test_no_resume_point_without_a_matching_checkpoint(tmp_path):
    ck = tmp_path / "checkpoints"
    ck.mkdir()
    assert resume_point(tmp_path, "abc") == (None, None)
    (tmp_path / "fingerprint.txt").write_text("abc\n")
    (ck / "last.ckpt").write_bytes(b"truncated")  # half-written file: not resumed
    assert resume_point(tmp_path, "abc") == (None, None)
    torch.save({"hyper_parameters": {}, "state_dict": {}}, ck / "last.ckpt")
    (tmp_path / "mlflow_run_id.txt").write_text("r1\n")
    assert resume_point(tmp_path, "abc") == (ck / "last.ckpt", "r1")
    assert resume_point(tmp_path, "other") == (None, None)  # another config or data


def _run(script, args, env, check=True):
    proc = subprocess.run(
        [sys.executable, str(script), *map(str, args)],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    if check and proc.returncode != 0:
        raise AssertionError(proc.stdout[-3000:] + proc.stderr[-3000:])
    return proc


@pytest.mark.slow
def test_sigkilled_training_resumes_to_the_same_weights_and_mlflow_run(
    tiny_train_params, tiny_splits, tmp_path
):
    p = copy.deepcopy(tiny_train_params)
    p["train"].update(batch_size=4, max_epochs=3)  # 24 rows: 6 steps per epoch
    pfile = tmp_path / "params.json"
    pfile.write_text(json.dumps(p))
    script = tmp_path / "run.py"
    script.write_text(RUN)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    env.pop("MLFLOW_TRACKING_URI", None)
    ref = tmp_path / "ref.ckpt"
    _run(script, [pfile, tiny_splits, ref, tmp_path / "ref-work", -1], env)

    env["MLFLOW_TRACKING_URI"] = f"sqlite:///{tmp_path / 'mlflow.db'}"
    env["MLFLOW_EXPERIMENT_NAME"] = "resume-test"
    out, work = tmp_path / "out.ckpt", tmp_path / "work"
    killed = _run(script, [pfile, tiny_splits, out, work, 9], env, check=False)  # epoch 2
    assert killed.returncode == -9, killed.stderr[-2000:]
    assert not out.exists()
    last, run_id = resume_point(work, train_fingerprint(check_params(p), "jerk", tiny_splits))
    assert last is not None and run_id
    assert torch.load(last, weights_only=True)["epoch"] == 0  # the first epoch's end

    resumed = _run(script, [pfile, tiny_splits, out, work, -1], env)
    assert "resuming after epoch 1" in resumed.stdout
    a = torch.load(ref, weights_only=True)
    b = torch.load(out, weights_only=True)
    assert a["global_step"] == b["global_step"] == 18
    assert a["state_dict"].keys() == b["state_dict"].keys()
    for k, v in a["state_dict"].items():
        assert torch.equal(v, b["state_dict"][k]), k  # bitwise: same batches, same noise
    assert not (work / "checkpoints").exists()  # removed after the finished fit
    curve = json.loads(out.with_suffix(".curve.json").read_text())  # kept through the kill
    assert curve == json.loads(ref.with_suffix(".curve.json").read_text())
    assert [r["epoch"] for r in curve] == [1, 2, 3] and all("val_loss" in r for r in curve)

    import mlflow

    mlflow.set_tracking_uri(env["MLFLOW_TRACKING_URI"])
    runs = mlflow.search_runs(experiment_names=["resume-test"], output_format="list")
    assert [r.info.run_id for r in runs] == [run_id]  # continued, not duplicated
    assert runs[0].data.tags["hatraj.resumed"] == "true"
    assert runs[0].info.status == "FINISHED"


RUN_DDP = textwrap.dedent(
    """
    import json, sys
    from pathlib import Path
    from hatraj.core.config import check_params
    from hatraj.learning.train import train_diffusion
    from hatraj.tracking.runs import mlflow_logger

    params = json.loads(Path(sys.argv[1]).read_text())
    splits, out, work = sys.argv[2:5]
    logger = mlflow_logger("train", "jerk")
    report = train_diffusion(check_params(params), "jerk", splits, out, work, logger)
    rank = report.pop("global_rank")
    report.pop("loss_curve")
    Path(out).with_name(f"rank{rank}.json").write_text(json.dumps(report))
    if rank == 0:
        logger.finalize("success")
    """
)


@pytest.mark.slow
def test_ddp_on_two_cpu_processes_writes_one_checkpoint_and_one_mlflow_run(
    tiny_train_params, tiny_splits, tmp_path
):
    p = copy.deepcopy(tiny_train_params)
    p["trainer"].update(accelerator="cpu", devices=2, strategy="ddp")
    p["train"].update(batch_size=4, max_epochs=2)
    pfile = tmp_path / "params.json"
    pfile.write_text(json.dumps(p))
    script = tmp_path / "run.py"
    script.write_text(RUN_DDP)
    env = {**os.environ, "MLFLOW_TRACKING_URI": f"sqlite:///{tmp_path / 'mlflow.db'}"}
    env["MLFLOW_EXPERIMENT_NAME"] = "ddp-test"
    out = tmp_path / "models" / "diffusion-jerk.ckpt"
    _run(script, [pfile, tiny_splits, out, tmp_path / "work"], env)
    ranks = {int(f.stem[4:]): json.loads(f.read_text()) for f in out.parent.glob("rank*.json")}
    assert sorted(ranks) == [0, 1] and all(r["world_size"] == 2 for r in ranks.values())
    # 24 rows over 2 processes of batch 4: 3 steps per epoch each, the same on both ranks
    assert ranks[0]["steps"] == ranks[1]["steps"] == 6
    assert [f.name for f in out.parent.glob("*.ckpt")] == [out.name]  # one, no temp left
    from hatraj.learning.ddpm import DiffusionModel
    from hatraj.planner.planner import Planner

    assert DiffusionModel.from_checkpoint(out).horizon == 16
    assert Planner.load(out, device="cpu", params=p).consistency is None  # a diffusion planner
    import mlflow

    mlflow.set_tracking_uri(env["MLFLOW_TRACKING_URI"])
    runs = mlflow.search_runs(experiment_names=["ddp-test"], output_format="list")
    assert len(runs) == 1 and runs[0].info.status == "FINISHED"
