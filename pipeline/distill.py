"""DVC stage `distill@{jerk,nojerk}`: models/diffusion-{v}.ckpt -> models/consistency-{v}.ckpt."""

from __future__ import annotations

from pathlib import Path

from hatraj.core.config import check_params, load_params
from hatraj.learning.distill import distill_consistency, distill_fingerprint
from hatraj.learning.train import resume_point, stage_parser
from hatraj.tracking.runs import finish_model_stage, log_sections, mlflow_logger


def main() -> None:
    args = stage_parser(__doc__).parse_args()
    # every section typed and checked, so a bad value anywhere stops us before any work
    params = check_params(load_params(args.params))
    teacher = Path(args.models) / f"diffusion-{args.variant}.ckpt"
    ckpt = Path(args.models) / f"consistency-{args.variant}.ckpt"
    work = Path(args.work or Path("build") / f"distill-{args.variant}")
    fp = distill_fingerprint(params, args.variant, teacher, args.splits)
    _, run_id = resume_point(work, fp)  # a killed run's checkpoint and MLflow run
    logger = mlflow_logger("distill", args.variant, run_id=run_id)
    log_sections(logger, params, ("distill", "jerk"))
    report = distill_consistency(
        params,
        args.variant,
        teacher,
        args.splits,
        ckpt,
        work,
        logger,
    )
    if report["global_rank"] == 0:  # DDP: the other ranks only trained
        finish_model_stage(logger, "distill", args.variant, report, ckpt, Path(args.reports))


if __name__ == "__main__":
    main()
