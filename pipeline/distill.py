"""DVC stage `distill@{jerk,nojerk}`: models/diffusion-{v}.ckpt -> models/consistency-{v}.ckpt."""

from __future__ import annotations

from pathlib import Path

from hatraj.core.config import load_params
from hatraj.learning.distill import distill_consistency
from hatraj.learning.train import stage_parser
from hatraj.tracking.runs import finish_model_stage, log_sections, mlflow_logger


def main() -> None:
    args = stage_parser(__doc__).parse_args()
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
