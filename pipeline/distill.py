"""DVC stage `distill@{jerk,nojerk}`: models/diffusion-{v}.ckpt -> models/consistency-{v}.ckpt."""

from __future__ import annotations

import argparse
from pathlib import Path

from hatraj.core.config import load_params
from hatraj.learning.distill import distill_consistency
from hatraj.tracking.runs import finish_model_stage, log_sections, mlflow_logger


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--variant", required=True, choices=["jerk", "nojerk"])
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--splits", default="data/splits")
    ap.add_argument("--models", default="models")
    ap.add_argument("--reports", default="reports")
    args = ap.parse_args()
    params = load_params(args.params)
    logger = mlflow_logger("distill", args.variant)
    log_sections(logger, params, ("distill", "jerk"))
    teacher = Path(args.models) / f"diffusion-{args.variant}.ckpt"
    ckpt = Path(args.models) / f"consistency-{args.variant}.ckpt"
    report = distill_consistency(
        params,
        args.variant,
        teacher,
        args.splits,
        ckpt,
        Path("build") / f"distill-{args.variant}",
        logger,
    )
    finish_model_stage(logger, "distill", args.variant, report, ckpt, Path(args.reports))


if __name__ == "__main__":
    main()
