"""Benchmark: dataset generation throughput (stored trajectories per core-second).

Runs the real `generate` code (paper's 2:8 RRT/RRT* mix, default budget from params.yaml) on
a fresh output folder. Usage: python benchmarks/bench_generate.py [--scenes N] [--workers W]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

from harness import machine_specs
from hatraj.core.config import check_params, load_params
from hatraj.data.generate import run_generate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenes", type=int, default=100)
    ap.add_argument("--shard-size", type=int, default=25)
    ap.add_argument("--workers", type=int, default=0)
    ap.add_argument("--params", default="params.yaml")
    args = ap.parse_args()
    params = load_params(args.params)
    params["generate"].update(
        n_scenes=args.scenes, shard_size=args.shard_size, workers=args.workers
    )
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        rep = run_generate(
            check_params(params),
            tmp,
            lambda st, d, n: print(f"  shard {d}/{n}: kept {st['kept']}/{st['scenes']}"),
        )
        wall = time.perf_counter() - t0
    print(json.dumps(rep, indent=1, sort_keys=True))
    cores = min(rep["workers"], os.cpu_count() or 1)
    print(
        f"machine: {machine_specs()}; "
        f"workers {rep['workers']}\n"
        f"stored trajectories: {rep['trajectories']} in {wall:.1f} s wall "
        f"-> {rep['trajectories'] / wall / cores:.2f} per core-second (wall x cores), "
        f"{rep['trajectories_per_core_s']:.2f} per core-second (worker process time); "
        "target >= 2"
    )


if __name__ == "__main__":
    main()
