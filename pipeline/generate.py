"""DVC stage `generate`: RRT/RRT* trajectories -> data/generated/shard-*.parquet."""

from __future__ import annotations

import argparse
import time

from hatraj.core.config import check_params, load_params
from hatraj.core.io import write_json_atomic
from hatraj.core.progress import StageProgress
from hatraj.data.generate import SECTIONS, run_generate
from hatraj.tracking.runs import log_metrics, stage_run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--out", default="data/generated")
    ap.add_argument("--report", default="reports/generate.json")
    args = ap.parse_args()
    # every section typed and checked, so a bad value anywhere stops us before any work
    params = check_params(load_params(args.params))
    totals = {"kept": 0, "scenes": 0}
    t0 = time.perf_counter()
    with StageProgress() as bar:
        bar.update("generate shards", 0, None, "starting workers...")

        def progress(stats: dict, done: int, total: int) -> None:
            totals["kept"] += stats["kept"]
            totals["scenes"] += stats["scenes"]
            rate = totals["kept"] / max(time.perf_counter() - t0, 1e-9)
            bar.update(
                "generate shards",
                done,
                total,
                f"scenes {totals['scenes']}  kept {totals['kept']}  "
                f"rejected {totals['scenes'] - totals['kept']}  {rate:.2f} traj/s",
            )

        report = run_generate(params, args.out, progress)
    write_json_atomic(report, args.report)
    with stage_run("generate", params.sections(SECTIONS)):
        log_metrics(report)
    print(
        f"generate: {report['trajectories']} trajectories from {report['scenes']} scenes, "
        f"{report['trajectories_per_core_s']:.2f} per core-second -> {args.out}"
    )


if __name__ == "__main__":
    main()
