"""DVC stage `follow`: closed-loop replanning on moving test scenes -> reports/dynamic.*."""

from __future__ import annotations

import argparse
import json
import os
import platform
from pathlib import Path

from hatraj.core.config import check_params, load_params
from hatraj.core.io import atomic_path, write_json_atomic, write_text_atomic
from hatraj.core.progress import StageProgress
from hatraj.data.moving import draw_moving_scenes
from hatraj.evaluation.follow import DYNAMIC_KEYS, METHODS, dynamic_markdown, follow_scenes
from hatraj.planner.planner import Planner
from hatraj.tracking.runs import log_metrics, stage_run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--checkpoint", default="models/consistency-jerk.ckpt")
    ap.add_argument("--reports", default="reports")
    args = ap.parse_args()
    params = check_params(load_params(args.params))
    cfg = params.follow
    planner = Planner.load(args.checkpoint, device="cpu", params=params)
    scenes = draw_moving_scenes(
        planner.collision, params.scene, params.moving, cfg.n_scenes, cfg.seed, ik_cfg=params.ik
    )
    with StageProgress() as progress:
        methods = (*METHODS, "monitored")  # the monitored cell beside the three
        rows, summary = follow_scenes(
            planner, scenes, methods, lambda d, n: progress.update("follow", d, n)
        )
    out = Path(args.reports)
    (out / "follow").mkdir(parents=True, exist_ok=True)
    for m, lines in rows.items():
        with atomic_path(out / "follow" / f"{m}.jsonl") as tmp:
            Path(tmp).write_text("".join(json.dumps(r) + "\n" for r in lines))
    metrics = {DYNAMIC_KEYS[m]: summary[m] for m in methods}
    write_json_atomic(metrics, out / "dynamic.json")
    machine = f"{platform.machine()}, {os.cpu_count()} cores, CPU"
    write_text_atomic(dynamic_markdown(summary, machine, "dvc repro follow"), out / "dynamic.md")
    with stage_run("follow", {"n_scenes": cfg.n_scenes, "seed": cfg.seed}):
        log_metrics(metrics)
    print(json.dumps(metrics, indent=1))


if __name__ == "__main__":
    main()
