"""DVC stage `train@{jerk,nojerk}`: data/splits -> models/diffusion-{variant}.ckpt."""

from __future__ import annotations

import hashlib
from pathlib import Path

from hatraj.core.config import load_params
from hatraj.learning.train import HPARAM_SECTIONS, stage_parser, train_diffusion
from hatraj.tracking.runs import finish_model_stage, log_sections, mlflow_logger


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def main() -> None:
    args = stage_parser(__doc__).parse_args()
    params = load_params(args.params)
    logger = mlflow_logger("train", args.variant)
    log_sections(logger, params, HPARAM_SECTIONS)
    splits = Path(args.splits)
    logger.log_hyperparams(
        {f"data.{n}_sha256": _sha(splits / f"{n}.parquet") for n in ("train", "val")}
    )
    ckpt = Path(args.models) / f"diffusion-{args.variant}.ckpt"
    work = Path("build") / f"train-{args.variant}"
    report = train_diffusion(params, args.variant, splits, ckpt, work, logger)
    finish_model_stage(logger, "train", args.variant, report, ckpt, Path(args.reports))


if __name__ == "__main__":
    main()
