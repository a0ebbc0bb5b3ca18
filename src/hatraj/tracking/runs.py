"""MLflow adapter for the pipeline stages (never used inside model math).

The store is ``MLFLOW_TRACKING_URI`` if set, else ``sqlite:///mlflow.db`` in the repository
root (MLflow 3 refuses the plain file store). All stages log into one experiment
(``MLFLOW_EXPERIMENT_NAME`` or "hatraj"), one run per stage (variant).
"""

from __future__ import annotations

import contextlib
import os
import subprocess
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from hatraj.core.config import Params

__all__ = [
    "experiment_name",
    "flatten",
    "log_metrics",
    "mlflow_logger",
    "stage_run",
    "tracking_uri",
]


def tracking_uri(root: str | Path = ".") -> str:
    uri = os.environ.get("MLFLOW_TRACKING_URI")
    if uri:
        return uri
    return f"sqlite:///{(Path(root).resolve() / 'mlflow.db').as_posix()}"


def experiment_name() -> str:
    return os.environ.get("MLFLOW_EXPERIMENT_NAME", "hatraj")


def flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested dict -> ``{"a.b": value}`` (lists kept as strings)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(flatten(v, f"{key}."))
        else:
            out[key] = v
    return out


def git_commit(root: str | Path = ".") -> str:
    try:
        return subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


@contextlib.contextmanager
def stage_run(stage: str, params: Mapping[str, Any], root: str | Path = ".") -> Iterator[Any]:
    """An MLflow run named ``stage`` with ``params`` and the git commit logged."""
    import mlflow

    mlflow.set_tracking_uri(tracking_uri(root))
    mlflow.set_experiment(experiment_name())
    with mlflow.start_run(run_name=stage) as run:
        mlflow.set_tags({"hatraj.stage": stage, "git_commit": git_commit(root)})
        flat = {k: str(v)[:6000] for k, v in flatten(params).items()}
        mlflow.log_params(flat)
        yield run


def log_metrics(metrics: Mapping[str, Any]) -> None:
    """Log the numeric leaves of a (nested) metrics dict."""
    import mlflow

    flat = {
        k.replace("/", "."): float(v)
        for k, v in flatten(metrics).items()
        if isinstance(v, int | float) and not isinstance(v, bool)
    }
    mlflow.log_metrics(flat)


def mlflow_logger(stage: str, variant: str, root: str | Path = ".", run_id: str | None = None):
    """Lightning's ``MLFlowLogger`` on the project's store, run ``<stage>-<variant>``; with
    ``run_id`` (a killed run that is being resumed) that run continues, tagged
    ``hatraj.resumed``, instead of a second one."""
    from lightning.pytorch.loggers import MLFlowLogger

    logger = MLFlowLogger(
        experiment_name=experiment_name(),
        run_name=f"{stage}-{variant}",
        tracking_uri=tracking_uri(root),
        log_model=False,
        tags={"hatraj.stage": stage, "hatraj.variant": variant, "git_commit": git_commit(root)},
        run_id=run_id,
    )
    if run_id:
        logger.experiment.set_tag(run_id, "hatraj.resumed", "true")
    return logger


def log_sections(logger: Any, params: Params, sections: tuple[str, ...]) -> None:
    """Log the given params sections (flattened, values as strings) on a Lightning logger."""
    flat = flatten(params.sections(sections))
    logger.log_hyperparams({k: str(v)[:6000] for k, v in flat.items()})


def curve_csv(rows: list[Mapping[str, Any]]) -> str:
    """Rows of dicts -> CSV text (the union of their keys as columns, first-seen order)."""
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    lines = [",".join(cols)]
    lines += [",".join("" if r.get(c) is None else f"{r[c]:.6g}" for c in cols) for r in rows]
    return "\n".join(lines) + "\n"


def finish_model_stage(
    logger: Any, stage: str, variant: str, report: dict[str, Any], ckpt: Path, reports: Path
) -> None:
    """Write ``reports/<stage>-<variant>.json`` (with the MLflow run id) and the per-epoch
    ``report["loss_curve"]`` as the DVC plot ``reports/curves/<stage>-<variant>.csv``, log
    the checkpoint as an artifact, close the run and print a one-line summary."""
    from hatraj.core.io import write_json_atomic, write_text_atomic

    report["mlflow_run_id"] = logger.run_id
    curve = report.pop("loss_curve", [])
    write_json_atomic(report, Path(reports) / f"{stage}-{variant}.json")
    write_text_atomic(curve_csv(curve), Path(reports) / "curves" / f"{stage}-{variant}.csv")
    logger.experiment.log_artifact(logger.run_id, str(ckpt))
    logger.finalize("success")
    print(
        f"{stage}@{variant}: {report['steps']} steps, "
        f"{report['train_samples_per_s']:.0f} samples/s -> {ckpt}"
    )
