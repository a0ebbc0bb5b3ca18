"""DVC stage `distill@{jerk,nojerk}`: models/diffusion-{v}.ckpt -> models/consistency-{v}.ckpt."""

from __future__ import annotations

import argparse
from pathlib import Path

from hatraj.config import load_params
from hatraj.distill import distill_consistency
from hatraj.io import write_json_atomic
from hatraj.tracking import flatten, mlflow_logger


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
    logger.log_hyperparams(
        {k: str(v)[:6000] for k, v in flatten({k: params[k] for k in ("distill", "jerk")}).items()}
    )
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
    report["mlflow_run_id"] = logger.run_id
    write_json_atomic(report, Path(args.reports) / f"distill-{args.variant}.json")
    logger.experiment.log_artifact(logger.run_id, str(ckpt))
    logger.finalize("success")
    print(
        f"distill@{args.variant}: {report['steps']} steps, "
        f"{report['train_samples_per_s']:.0f} samples/s -> {ckpt}"
    )


if __name__ == "__main__":
    main()
