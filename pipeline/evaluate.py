"""DVC stage `evaluate`: Tables I-III, metrics, per-scene results, figures, MLflow run."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import torch

from hatraj.core.config import check_params, load_params
from hatraj.core.io import atomic_path, write_json_atomic, write_text_atomic
from hatraj.core.progress import StageProgress
from hatraj.data.dataset import read_table, trajectories
from hatraj.data.scene import scene_to_dict
from hatraj.evaluation.evaluate import (
    METHOD_LABELS,
    run_evaluate,
    success_vs_candidates,
)
from hatraj.evaluation.figures import (
    chain_figure,
    comparison_figure,
    noise_injection_figure,
    save_figure,
    scene_figure,
)
from hatraj.evaluation.report import flat_metrics, markdown_tables, table_columns
from hatraj.evaluation.viewer import viewer_html, write_viewer
from hatraj.learning.condition import Condition
from hatraj.robot.factory import make_collision_model
from hatraj.sampling import constraint_cost, sample
from hatraj.tracking.pyfunc import log_planner_model
from hatraj.tracking.runs import curve_csv

SECTIONS = (
    "evaluate",
    "guidance",
    "consistency_guidance",
    "refine",
    "smoothing",
    "jerk",
    "ik",
    "generate",
    "viewer",
)


def _viewers(run, params, collision, out: Path) -> list[Path]:
    """One interactive viewer per scene of the first ``viewer.scenes`` test scenes, with the
    strictly selected trajectory of every method (``reports/viewer/<scene_id>.html``)."""
    cfg = params.viewer
    for old in out.glob("*.html"):
        old.unlink()  # a shorter list this run must not leave last run's pages behind
    paths = []
    for scene in run.scenes[: cfg.scenes]:
        plans = {
            METHOD_LABELS.get(r["method"], r["method"]): None
            if r["trajectory_strict"] is None
            else np.asarray(r["trajectory_strict"])
            for r in run.rows
            if r["scene_id"] == scene.scene_id
        }
        html = viewer_html(collision, scene, plans, params.jerk.dt, cfg)
        paths.append(write_viewer(html, out / f"{scene.scene_id}.html"))
    return paths


def _figures(run, params, collision, test_path: Path, out: Path) -> list[Path]:
    scene = run.scenes[0]
    table = read_table(test_path)
    traj = trajectories(table)[0]
    cond = Condition.from_scenes([scene], np.asarray(table.column("q_goal")[0].as_py())[None])
    paths = [save_figure(scene_figure(collision, scene, traj), out / "scene.png")]
    d = run.models["diffusion_jerk"]
    fig = noise_injection_figure(collision, scene, traj, d.normalizer.cpu(), d.sched)
    paths.append(save_figure(fig, out / "noise_injection.png"))
    # the guided x0 chain of each sampler on the first test scene
    for name, guide, panels, title, file in (
        ("diffusion_jerk", params.guidance, 6, "diffusion x̂0", "diffusion_chain.png"),
        (
            "consistency_jerk",
            params.consistency_guidance,
            0,
            "consistency",
            "consistency_steps.png",
        ),
    ):
        m = run.models[name]
        c = cond.to(m.device)
        res = sample(
            m,
            c,
            1,
            cost=constraint_cost(collision, c),
            guidance=guide,
            generator=torch.Generator(device=m.device).manual_seed(0),
            return_chain=True,
        )
        chain = res.x0_chain[:, 0, 0].double().cpu().numpy()
        fig = chain_figure(
            collision, scene, chain, res.timesteps, panels or len(res.timesteps), title
        )
        paths.append(save_figure(fig, out / file))
    paths.append(
        save_figure(comparison_figure(run.summary, METHOD_LABELS), out / "comparison.png")
    )
    return paths


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--splits", default="data/splits")
    ap.add_argument("--models", default="models")
    ap.add_argument("--reports", default="reports")
    ap.add_argument(
        "--dynamic",
        default="reports/dynamic.json",
        help="the follow stage's summaries, merged into metrics.json and the tables "
        "(skipped with a note when the file does not exist)",
    )
    args = ap.parse_args()
    # every section typed and checked, so a bad value anywhere stops us before any work
    params = check_params(load_params(args.params))
    collision = make_collision_model(params.robot, params.collision)
    test_path = Path(args.splits) / "test.parquet"
    reports = Path(args.reports)
    with StageProgress() as bar:

        def progress(name: str, done: int, total: int) -> None:
            bar.update(f"evaluate {name}", done, total, "scenes")

        run = run_evaluate(params, collision, test_path, args.models, progress)
    dynamic = None
    if Path(args.dynamic).exists():
        dynamic = json.loads(Path(args.dynamic).read_text())
    else:
        print(f"note: {args.dynamic} not found (run the follow stage): no dynamic metrics")
    metrics = flat_metrics(run.summary, run.claims, dynamic, run.shifted)
    write_json_atomic(metrics, reports / "metrics.json")
    tables = markdown_tables(
        run.summary, run.claims, METHOD_LABELS, run.device, dynamic, run.shifted
    )
    write_text_atomic(tables, reports / "tables.md")
    with atomic_path(reports / "per_scene.parquet") as tmp:
        pq.write_table(pa.Table.from_pylist(run.rows), tmp)
    write_text_atomic(
        curve_csv(success_vs_candidates(run.summary)), reports / "success_vs_candidates.csv"
    )
    figures = []
    if params.evaluate.figures:
        figures = _figures(run, params, collision, test_path, reports / "figures")
    viewers = _viewers(run, params, collision, reports / "viewer")

    import mlflow

    from hatraj.tracking.runs import log_metrics, stage_run

    with stage_run("evaluate", params.sections(SECTIONS)):
        log_metrics({k: v for k, v in metrics.items() if v is not None})
        for name in ("train-jerk", "train-nojerk", "distill-jerk", "distill-nojerk"):
            rep = reports / f"{name}.json"
            if rep.exists():
                run_id = json.loads(rep.read_text()).get("mlflow_run_id")
                if run_id:
                    mlflow.set_tag(f"hatraj.{name}_run_id", run_id)
        cols = table_columns(run.summary, METHOD_LABELS)
        mlflow.log_table(
            {k: [np.nan if v is None else v for v in vs] for k, vs in cols.items()},
            "tables/all_methods.json",
        )
        for pair, file in (
            (("diffusion_jerk", "diffusion_nojerk"), "tables/table1_diffusion.json"),
            (("consistency_jerk", "consistency_nojerk"), "tables/table2_consistency.json"),
        ):
            sub = {m: run.summary[m] for m in pair if m in run.summary}
            if sub:
                c = table_columns(sub, METHOD_LABELS)
                mlflow.log_table(
                    {k: [np.nan if v is None else v for v in vs] for k, vs in c.items()}, file
                )
        mlflow.log_artifact(str(reports / "tables.md"))
        for f in figures:
            mlflow.log_artifact(str(f), "figures")
        for f in viewers:  # the MLflow UI shows HTML artifacts inline
            mlflow.log_artifact(str(f), "viewer")
        mlflow.log_artifact(str(reports / "success_vs_candidates.csv"))
        # the consistency planner as a servable pyfunc model (models:/hatraj-planner/latest)
        log_planner_model(
            Path(args.models) / "consistency-jerk.ckpt",
            args.params,
            params.evaluate.n_candidates,
            scene_to_dict(run.scenes[0]),
        )
    print(tables)


if __name__ == "__main__":
    main()
