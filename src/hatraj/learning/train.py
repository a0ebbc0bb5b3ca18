"""Train one diffusion variant (``jerk``: lambda_jerk from params, ``nojerk``: 0)."""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import lightning as L
import torch
from lightning.pytorch.callbacks import Callback, ModelCheckpoint

from hatraj.core.config import (
    ConfigError,
    DistillConfig,
    JerkConfig,
    Params,
    TrainConfig,
    TrainerConfig,
)
from hatraj.core.progress import LineProgress
from hatraj.learning.datamodule import TrajectoryDataModule
from hatraj.learning.ddpm import (
    CHECKPOINT_FORMAT,
    DiffusionModel,
    build_unet,
    safe_load_checkpoint,
)
from hatraj.robot.factory import make_robot

__all__ = [
    "VARIANTS",
    "LossCurve",
    "fingerprint",
    "fit_and_save",
    "fit_report",
    "lambda_for_variant",
    "resume_point",
    "train_diffusion",
    "train_fingerprint",
]

VARIANTS = ("jerk", "nojerk")
HPARAM_SECTIONS = ("model", "diffusion", "jerk", "train", "robot", "collision")


def lambda_for_variant(jerk: JerkConfig, variant: str) -> float:
    """``jerk`` -> ``jerk.lambda_jerk``; ``nojerk`` -> 0 (same everything else)."""
    if variant not in VARIANTS:
        raise ConfigError(f"variant must be one of {VARIANTS}, got {variant!r}")
    return jerk.lambda_jerk if variant == "jerk" else 0.0


class _Throughput(Callback):
    """Training samples per second over the fit (excluding validation)."""

    def __init__(self) -> None:
        self.samples = 0
        self.seconds = 0.0
        self._t = 0.0

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        self._t = time.perf_counter()

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        if torch.cuda.is_available():
            torch.cuda.synchronize()
        self.seconds += time.perf_counter() - self._t
        self.samples += int(batch["trajectory"].shape[0])


class _EpochLines(Callback):
    """One progress line per epoch (at most every ``every_s``) when the output is not a
    terminal, where Lightning's bar prints nothing readable: epoch, step, losses, ETA."""

    def __init__(self, label: str, every_s: float = 30.0) -> None:
        self.lines = LineProgress(every_s=every_s)
        self.label = label

    def on_train_epoch_end(self, trainer, pl_module) -> None:
        m = trainer.callback_metrics
        losses = "  ".join(
            f"{k} {float(v):.4g}" for k, v in sorted(m.items()) if k.endswith("loss")
        )
        tail = f", {losses}" if losses else ""
        if trainer.max_steps and trainer.max_steps > 0:  # the step budget ends the fit
            done = f"steps, epoch {trainer.current_epoch + 1}{tail}"
            self.lines.update(self.label, trainer.global_step, trainer.max_steps, done)
            return
        total = trainer.max_epochs if trainer.max_epochs and trainer.max_epochs > 0 else None
        done = f"epochs, step {trainer.global_step}{tail}"
        self.lines.update(self.label, trainer.current_epoch + 1, total, done)


class _RngState(Callback):
    """Carries the global torch RNG (timesteps, noise of every training step) through a
    checkpoint, restored when the first epoch after a resume starts (after Lightning's
    sanity validation, which draws from it too), so that a resumed run continues the same
    random stream as an uninterrupted one."""

    def __init__(self) -> None:
        self._pending: torch.Tensor | None = None

    def state_dict(self) -> dict[str, Any]:
        return {"torch": torch.get_rng_state()}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self._pending = state_dict["torch"]

    def on_train_epoch_start(self, trainer, pl_module) -> None:
        if self._pending is not None:
            torch.set_rng_state(self._pending)
            self._pending = None


class LossCurve(Callback):
    """Per-epoch losses (every logged ``*loss*`` metric, ``/`` written ``_``) with epoch and
    step: the rows of the stage's DVC plot. Kept in the checkpoint, so a resumed run's
    curve still starts at epoch 1."""

    def __init__(self) -> None:
        self.rows: list[dict[str, float]] = []

    def state_dict(self) -> dict[str, Any]:
        return {"rows": list(self.rows)}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self.rows = list(state_dict["rows"])

    def on_train_epoch_end(self, trainer, pl_module) -> None:
        row = {"epoch": trainer.current_epoch + 1, "step": trainer.global_step}
        for k, v in sorted(trainer.callback_metrics.items()):
            if "loss" in k:
                row[k.replace("/", "_")] = float(v)
        self.rows.append(row)


def _file_digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def fingerprint(config: Mapping[str, Any], files: list[str | Path]) -> str:
    """What a run depends on: its config (JSON) and the content of its input ``files``. A
    checkpoint left by a killed run is resumed only by a run with the same fingerprint."""
    h = hashlib.sha256(json.dumps(config, sort_keys=True, default=str).encode())
    for f in files:
        h.update(_file_digest(Path(f)).encode())
    return h.hexdigest()[:32]


def resume_point(work_dir: str | Path, fp: str) -> tuple[Path | None, str | None]:
    """``(last checkpoint, MLflow run id)`` a killed run with fingerprint ``fp`` left in
    ``work_dir`` (both None when there is none, or it belongs to another
    config or data, or it is not a loadable safe checkpoint)."""
    work_dir = Path(work_dir)
    last, fp_file = work_dir / "checkpoints" / "last.ckpt", work_dir / "fingerprint.txt"
    if not (last.is_file() and fp_file.is_file()) or fp_file.read_text().strip() != fp:
        return None, None
    try:
        safe_load_checkpoint(last)
    except (OSError, ValueError):
        return None, None
    run_file = work_dir / "mlflow_run_id.txt"
    return last, (run_file.read_text().strip() or None) if run_file.is_file() else None


def fit_and_save(
    module: L.LightningModule,
    dm: L.LightningDataModule,
    cfg: TrainConfig | DistillConfig,
    trainer_cfg: TrainerConfig,
    ckpt_out: str | Path,
    work_dir: str | Path,
    logger: Any = None,
    fast_dev_run: bool = False,
    fp: str | None = None,
) -> tuple[L.Trainer, _Throughput, float]:
    """Fit with a Lightning Trainer set by ``trainer_cfg`` (hardware, DDP) and ``cfg`` (the
    ``train:`` or ``distill:`` budget) and write the final checkpoint to ``ckpt_out`` via a
    temp file and rename (rank 0 only under DDP; every rank returns).

    Every epoch ends with ``work_dir/checkpoints/last.ckpt`` (written atomically, with the
    RNG state and the run's fingerprint ``fp``); a run with the same ``fp`` started after a
    kill resumes from it (``ckpt_path``, loaded with ``weights_only=True``) and reaches the
    same weights as an uninterrupted run. The directory is removed after a finished fit."""
    work_dir = Path(work_dir)
    ckdir = work_dir / "checkpoints"
    resume, _ = resume_point(work_dir, fp) if fp else (None, None)
    if resume is None:
        shutil.rmtree(ckdir, ignore_errors=True)
    ckdir.mkdir(parents=True, exist_ok=True)
    if fp:
        (work_dir / "fingerprint.txt").write_text(fp + "\n")
    run_id = getattr(logger, "run_id", None)
    if run_id:
        (work_dir / "mlflow_run_id.txt").write_text(str(run_id) + "\n")
    ckpt_cb = ModelCheckpoint(
        dirpath=ckdir, filename="last", every_n_epochs=1, enable_version_counter=False
    )
    speed = _Throughput()
    trainer = L.Trainer(
        accelerator=trainer_cfg.accelerator,
        devices=trainer_cfg.devices,
        num_nodes=trainer_cfg.num_nodes,
        strategy=trainer_cfg.strategy,
        precision=trainer_cfg.precision,
        max_epochs=cfg.max_epochs,
        max_steps=cfg.max_steps,
        gradient_clip_val=cfg.grad_clip or None,
        log_every_n_steps=trainer_cfg.log_every_n_steps,
        logger=logger if logger is not None else False,
        callbacks=[ckpt_cb, speed, _RngState(), LossCurve()]
        + ([] if sys.stdout.isatty() else [_EpochLines(Path(ckpt_out).stem)]),
        default_root_dir=str(work_dir),
        fast_dev_run=fast_dev_run,
        enable_model_summary=False,
    )
    if resume is not None:
        done = safe_load_checkpoint(resume)["epoch"]
        print(f"{Path(ckpt_out).stem}: resuming after epoch {done + 1} from {resume}", flush=True)
    t0 = time.perf_counter()
    trainer.fit(
        module,
        datamodule=dm,
        ckpt_path=None if resume is None else str(resume),
        weights_only=True,
    )
    wall = time.perf_counter() - t0
    ckpt_out = Path(ckpt_out)
    ckpt_out.parent.mkdir(parents=True, exist_ok=True)
    tmp = ckpt_out.with_name(f".{ckpt_out.name}.tmp")
    # every rank takes part (DDP: rank 0 writes, then a barrier); the format safe_load reads
    trainer.save_checkpoint(tmp, weights_only=False)
    if trainer.is_global_zero:
        os.replace(tmp, ckpt_out)
        shutil.rmtree(ckdir, ignore_errors=True)
    return trainer, speed, wall


def train_fingerprint(params: Params, variant: str, split_dir: str | Path) -> str:
    """The :func:`fingerprint` of a ``train@variant`` run: its params sections and splits."""
    sections = (*HPARAM_SECTIONS, "trainer")
    config = {"stage": "train", "variant": variant, **params.sections(sections)}
    return fingerprint(config, [Path(split_dir) / f"{n}.parquet" for n in ("train", "val")])


def train_diffusion(
    params: Params,
    variant: str,
    split_dir: str | Path,
    ckpt_out: str | Path,
    work_dir: str | Path,
    logger: Any = None,
    fast_dev_run: bool = False,
) -> dict[str, Any]:
    """Fit the ``variant`` diffusion model on ``split_dir``; write the final checkpoint to
    ``ckpt_out`` (atomically) and return the report (final losses, throughput)."""
    cfg, trainer_cfg, model_cfg = params.train, params.trainer, params.model
    lam = lambda_for_variant(params.jerk, variant)
    L.seed_everything(cfg.seed, workers=True)
    diff_cfg = params.diffusion
    dm = TrajectoryDataModule(
        split_dir,
        cfg.batch_size,
        trainer_cfg.num_workers,
        cfg.seed,
        residual=diff_cfg.parameterization == "residual",
        norm_eps=diff_cfg.norm_eps,
    )
    dm.setup()
    horizon = dm.horizon
    robot = make_robot(params.robot)
    hp: dict[str, Any] = params.sections(HPARAM_SECTIONS)
    hp.update(
        horizon=horizon,
        lambda_jerk=lam,
        variant=variant,
        checkpoint_format=CHECKPOINT_FORMAT,
        robot_digest=robot.digest,
        params=params.as_dict(),  # what planning needs: Planner.load without a params file
    )
    module = DiffusionModel(build_unet(model_cfg, horizon), dm.normalizer, robot.chain, hp)
    fp = train_fingerprint(params, variant, split_dir)
    trainer, speed, wall = fit_and_save(
        module, dm, cfg, trainer_cfg, ckpt_out, work_dir, logger, fast_dev_run, fp
    )
    return fit_report(trainer, speed, wall, dm, module.net, variant, lam)


def stage_parser(description: str | None) -> argparse.ArgumentParser:
    """Arguments of the ``train@`` / ``distill@`` stage scripts: ``--variant``, ``--params``,
    ``--splits``, ``--models``, ``--reports``, ``--work``."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--variant", required=True, choices=["jerk", "nojerk"])
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--splits", default="data/splits")
    ap.add_argument("--models", default="models")
    ap.add_argument("--reports", default="reports")
    ap.add_argument(
        "--work", default=None, help="epoch checkpoints (default build/<stage>-<variant>)"
    )
    return ap


def fit_report(
    trainer: L.Trainer,
    speed: _Throughput,
    wall: float,
    dm: TrajectoryDataModule,
    net: torch.nn.Module,
    variant: str,
    lam: float,
) -> dict[str, Any]:
    """The stage report: sizes, steps, throughput, the final logged metrics and
    ``loss_curve`` (per-epoch rows of :class:`LossCurve`)."""
    metrics = {k: float(v) for k, v in trainer.callback_metrics.items()}
    curve = next((c.rows for c in trainer.callbacks if isinstance(c, LossCurve)), [])
    return {
        "variant": variant,
        "lambda_jerk": lam,
        "epochs": int(trainer.current_epoch),
        "steps": int(trainer.global_step),
        "train_samples": len(dm.train_ds),
        "val_samples": len(dm.val_ds),
        "parameters": sum(p.numel() for p in net.parameters()),
        "wall_s": wall,
        "train_samples_per_s": speed.samples / speed.seconds if speed.seconds else 0.0,
        "device": str(next(net.parameters()).device),
        "world_size": int(trainer.world_size),
        "global_rank": int(trainer.global_rank),
        **metrics,
        "loss_curve": curve,
    }
