"""Distill one diffusion variant into a consistency model (``distill@{jerk,nojerk}``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import lightning as L

from hatraj.core.config import Params
from hatraj.learning.consistency import ConsistencyModel
from hatraj.learning.datamodule import TrajectoryDataModule
from hatraj.learning.ddpm import DiffusionModel
from hatraj.learning.train import fingerprint, fit_and_save, fit_report, lambda_for_variant

__all__ = ["distill_consistency", "distill_fingerprint"]


def distill_fingerprint(
    params: Params, variant: str, teacher_ckpt: str | Path, split_dir: str | Path
) -> str:
    """The fingerprint of a ``distill@variant`` run: its params sections, teacher, splits."""
    config = {
        "stage": "distill",
        "variant": variant,
        **params.sections(("distill", "jerk", "trainer")),
    }
    files = [Path(teacher_ckpt)] + [Path(split_dir) / f"{n}.parquet" for n in ("train", "val")]
    return fingerprint(config, files)


def distill_consistency(
    params: Params,
    variant: str,
    teacher_ckpt: str | Path,
    split_dir: str | Path,
    ckpt_out: str | Path,
    work_dir: str | Path,
    logger: Any = None,
    fast_dev_run: bool = False,
) -> dict[str, Any]:
    """Student and EMA target initialised from the ``variant`` teacher; the jerk term uses
    the variant's lambda (``jerk``: ``jerk.lambda_jerk``, ``nojerk``: 0). The teacher's
    model, schedule, robot and normalizer are kept; ``distill`` and ``jerk`` come from
    ``params``."""
    cfg, trainer_cfg = params.distill, params.trainer
    lam = lambda_for_variant(params.jerk, variant)
    teacher = DiffusionModel.from_checkpoint(teacher_ckpt)
    L.seed_everything(cfg.seed, workers=True)
    dm = TrajectoryDataModule(split_dir, cfg.batch_size, trainer_cfg.num_workers, cfg.seed)
    dm.setup()
    if dm.horizon != teacher.horizon:
        raise ValueError(
            f"{split_dir}: horizon {dm.horizon} differs from the teacher's {teacher.horizon}"
        )
    hp = dict(teacher.hparams)
    # the params planning reads: this run's, the teacher's model sections kept
    model_sections = {n: hp[n] for n in ("model", "diffusion", "train", "robot", "collision")}
    hp.update(
        params={**params.as_dict(), **model_sections, "jerk": params.section("jerk")},
        distill=params.section("distill"),
        jerk=params.section("jerk"),
        lambda_jerk=lam,
        variant=variant,
        teacher=str(teacher_ckpt),
    )
    module = ConsistencyModel(teacher.net, teacher.normalizer, teacher.chain, hp)
    fp = distill_fingerprint(params, variant, teacher_ckpt, split_dir)
    trainer, speed, wall = fit_and_save(
        module, dm, cfg, trainer_cfg, ckpt_out, work_dir, logger, fast_dev_run, fp
    )
    return fit_report(trainer, speed, wall, dm, module.student, variant, lam)
