"""DVC stage `train@{jerk,nojerk}`: data/splits -> models/diffusion-{variant}.ckpt."""

from __future__ import annotations

import hashlib
from pathlib import Path

from hatraj.core.config import check_params, load_params
from hatraj.learning.train import (
    HPARAM_SECTIONS,
    resume_point,
    stage_parser,
    train_diffusion,
    train_fingerprint,
)
from hatraj.tracking.runs import finish_model_stage, log_sections, mlflow_logger


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def main() -> None:
    args = stage_parser(__doc__).parse_args()
    # every section typed and checked, so a bad value anywhere stops us before any work
    params = check_params(load_params(args.params))
    splits = Path(args.splits)
    work = Path(args.work or Path("build") / f"train-{args.variant}")
    _, run_id = resume_point(work, train_fingerprint(params, args.variant, splits))
    logger = mlflow_logger("train", args.variant, run_id=run_id)  # a killed run's, if any
    log_sections(logger, params, HPARAM_SECTIONS)
    logger.log_hyperparams(
        {f"data.{n}_sha256": _sha(splits / f"{n}.parquet") for n in ("train", "val")}
    )
    ckpt = Path(args.models) / f"diffusion-{args.variant}.ckpt"
    report = train_diffusion(params, args.variant, splits, ckpt, work, logger)
    if report["global_rank"] == 0:  # DDP: the other ranks only trained
        finish_model_stage(logger, "train", args.variant, report, ckpt, Path(args.reports))


if __name__ == "__main__":
    main()
