"""DVC stage `train@{jerk,nojerk}`: data/splits -> models/diffusion-{variant}.ckpt."""

from __future__ import annotations

import argparse
import hashlib
from pathlib import Path

from hatraj.config import load_params
from hatraj.io import write_json_atomic
from hatraj.tracking import flatten, mlflow_logger
from hatraj.train import HPARAM_SECTIONS, train_diffusion


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--variant", required=True, choices=["jerk", "nojerk"])
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--splits", default="data/splits")
    ap.add_argument("--models", default="models")
    ap.add_argument("--reports", default="reports")
    args = ap.parse_args()
    params = load_params(args.params)
    logger = mlflow_logger("train", args.variant)
    hp = flatten({k: params[k] for k in HPARAM_SECTIONS})
    logger.log_hyperparams({k: str(v)[:6000] for k, v in hp.items()})
    splits = Path(args.splits)
    logger.log_hyperparams(
        {f"data.{n}_sha256": _sha(splits / f"{n}.parquet") for n in ("train", "val")}
    )
    ckpt = Path(args.models) / f"diffusion-{args.variant}.ckpt"
    work = Path("build") / f"train-{args.variant}"
    report = train_diffusion(params, args.variant, splits, ckpt, work, logger)
    report["mlflow_run_id"] = logger.run_id
    write_json_atomic(report, Path(args.reports) / f"train-{args.variant}.json")
    logger.experiment.log_artifact(logger.run_id, str(ckpt))
    logger.finalize("success")
    print(
        f"train@{args.variant}: {report['steps']} steps, "
        f"{report['train_samples_per_s']:.0f} samples/s -> {ckpt}"
    )


if __name__ == "__main__":
    main()
