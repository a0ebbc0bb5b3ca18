"""Benchmark: the time law (``hatraj.execution.time_law``) on the test split's paths.

For each setting (TOPP-RA grid points; with and without the speed-and-separation bound):
the time per path (median / p95 ms, what a plan call adds), the executed duration, the
uniform stretch that the jerk limit needs, the peak velocity / acceleration / jerk over
their limits (<= 1 everywhere), the distance of the executed positions from the checked
polyline, and the share of motions within the strict separation bound.

    python benchmarks/bench_time_law.py --split data/splits/test.parquet --n 50
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import time

import numpy as np

from hatraj.core.config import check_params, load_params
from hatraj.data.dataset import read_table, trajectories
from hatraj.evaluation.executed import separation_compliance
from hatraj.execution import separation_profile, time_law
from hatraj.execution.time_law import path_deviation
from hatraj.robot.factory import make_collision_model


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--split", default="data/splits/test.parquet")
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--grids", default="50,100,200")
    args = ap.parse_args()
    p = check_params(load_params(args.params))
    collision = make_collision_model(p.robot, p.collision)
    table = read_table(args.split)
    paths = trajectories(table)[: args.n]
    caps = [np.asarray(c, float).reshape(-1, 7) for c in table.column("capsules").to_pylist()]
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores; {len(paths)} paths")
    time_law(paths[0], p.execution)  # imports and first-call setup
    for grid in (int(g) for g in args.grids.split(",")):
        for sep in (False, True):
            cfg = dataclasses.replace(p.execution, gridpoints=grid, separation=sep)
            ms, dur, k, worst, dev, ssm = [], [], [], 0.0, 0.0, []
            for path, c in zip(paths, caps):
                t0 = time.perf_counter()
                prof = separation_profile(collision, path, c) if sep else None
                m = time_law(path, cfg, separation=prof)
                ms.append(1e3 * (time.perf_counter() - t0))
                dur.append(m.duration)
                k.append(m.stretch)
                worst = max(worst, *m.peak_ratios().values())
                dev = max(dev, path_deviation(m, path))
                ssm.append(separation_compliance(collision, m, c, cfg) >= 1.0)
            print(
                f"grid {grid:3d}, separation bound {'on ' if sep else 'off'}: "
                f"{np.median(ms):5.1f} ms median, {np.percentile(ms, 95):5.1f} p95; duration "
                f"{np.median(dur):.2f} s median, {np.max(dur):.2f} max; jerk stretch "
                f"{np.median(k):.2f} median; worst peak / limit {worst:.3f}; max deviation "
                f"from the polyline {dev * 1e3:.2f} mrad; strict SSM everywhere "
                f"{100 * np.mean(ssm):.0f} %"
            )


if __name__ == "__main__":
    main()
