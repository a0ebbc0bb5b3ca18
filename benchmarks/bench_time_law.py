"""Benchmark: the time law (``hatraj.execution.time_law``) on the test split's paths.

For each setting (TOPP-RA grid points; the jerk limit by stretching TOPP-RA's acceleration
steps or by averaging its profile, ``execution.jerk_filter``, at the full or the scaled
acceleration and jerk limits, ``execution.acceleration_scaling``; with and without the
speed-and-separation bound):
the time per path (median / p95 ms, what a plan call adds), the executed duration, the
uniform stretch that the jerk limit needs, the peak velocity / acceleration / jerk over
their limits (<= 1 everywhere), the distance of the executed positions from the checked
polyline, and the share of motions within the strict separation bound.

Against Ruckig (``ruckig``, jerk-limited time-optimal state-to-state motion; its community
version has no intermediate waypoints, so the only way it follows a checked path exactly is
rest-to-rest between consecutive waypoints with phase synchronization, a straight joint
line each): the same paths, limits and controller rate; duration, compute time, limit
compliance and deviation. Writes ``reports/time_law.md``.

    python benchmarks/bench_time_law.py --split data/splits/test.parquet --n 50
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from harness import machine_specs
from hatraj.core.config import ExecutionConfig, check_params, load_params
from hatraj.core.io import write_text_atomic
from hatraj.data.dataset import read_table, trajectories
from hatraj.evaluation.executed import separation_compliance
from hatraj.execution import separation_profile, time_law
from hatraj.execution.time_law import path_deviation
from hatraj.robot.factory import make_collision_model


def ruckig_through_waypoints(path: np.ndarray, cfg: ExecutionConfig) -> tuple:
    """Ruckig rest-to-rest between consecutive waypoints of ``path [T, 6]`` (phase
    synchronized: each segment a straight joint line), sampled at ``cfg.rate_hz``: returns
    ``(duration s, positions [N, 6], velocities, accelerations, compute s)``."""
    from ruckig import InputParameter, Result, Ruckig, Synchronization, Trajectory

    t0 = time.perf_counter()
    otg, inp = Ruckig(6), InputParameter(6)
    inp.max_velocity = list(cfg.velocity_limits)
    inp.max_acceleration = list(cfg.acceleration_limits)
    inp.max_jerk = list(cfg.jerk_limits)
    inp.synchronization = Synchronization.Phase
    segs = []
    for a, b in zip(path[:-1], path[1:]):
        if np.abs(b - a).max() < 1e-12:
            continue
        inp.current_position, inp.target_position = list(a), list(b)
        inp.current_velocity = inp.current_acceleration = [0.0] * 6
        inp.target_velocity = inp.target_acceleration = [0.0] * 6
        traj = Trajectory(6)
        if otg.calculate(inp, traj) not in (Result.Working, Result.Finished):
            raise RuntimeError("ruckig: no trajectory")
        segs.append(traj)
    period = 1.0 / cfg.rate_hz
    total = sum(t.duration for t in segs)
    ends = np.cumsum([0.0] + [t.duration for t in segs])
    q, v, acc = [], [], []
    for t in np.arange(0.0, total + 1e-12, period):
        k = min(int(np.searchsorted(ends, t, side="right") - 1), len(segs) - 1)
        p_, v_, a_ = segs[k].at_time(t - ends[k])
        q.append(p_)
        v.append(v_)
        acc.append(a_)
    return total, np.asarray(q), np.asarray(v), np.asarray(acc), time.perf_counter() - t0


def _ratio(v: np.ndarray, acc: np.ndarray, cfg: ExecutionConfig) -> float:
    j = np.diff(acc, axis=0) * cfg.rate_hz
    return max(
        float((np.abs(v) / np.asarray(cfg.velocity_limits)).max()),
        float((np.abs(acc) / np.asarray(cfg.acceleration_limits)).max()),
        float((np.abs(j) / np.asarray(cfg.jerk_limits)).max()),
    )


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
    print(f"machine: {machine_specs()}; {len(paths)} paths")
    time_law(paths[0], p.execution)  # imports and first-call setup
    lines = []
    runs = [(f"grid {int(g):3d}", {"gridpoints": int(g)}) for g in args.grids.split(",")]
    runs += [  # the jerk limit: TOPP-RA's steps stretched (before) vs its profile averaged
        ("stretch only, full limits", {"jerk_filter": False, "acceleration_scaling": 1.0}),
        ("window average, full limits", {"jerk_filter": True, "acceleration_scaling": 1.0}),
        ("window average, half acc. / jerk", {"jerk_filter": True, "acceleration_scaling": 0.5}),
    ]
    for name, over in runs:
        for sep in (False, True):
            cfg = dataclasses.replace(p.execution, **over, separation=sep)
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
            lines.append(
                f"{name}, separation bound {'on ' if sep else 'off'}: "
                f"{np.median(ms):5.1f} ms median, {np.percentile(ms, 95):5.1f} p95; duration "
                f"{np.median(dur):.2f} s median, {np.max(dur):.2f} max; jerk stretch "
                f"{np.median(k):.2f} median; worst peak / limit {worst:.3f}; max deviation "
                f"from the polyline {dev * 1e3:.2f} mrad; strict SSM everywhere "
                f"{100 * np.mean(ssm):.0f} %"
            )
            print(lines[-1], flush=True)
    try:
        import ruckig
    except ImportError:
        lines.append("Ruckig: not installed (`pip install ruckig`), not compared")
    else:
        cfg = dataclasses.replace(p.execution, separation=False)
        ours, theirs, ms_o, ms_r, worst_o, worst_r, dev_r = [], [], [], [], 0.0, 0.0, 0.0
        for path in paths:
            t0 = time.perf_counter()
            m = time_law(path, cfg)
            ms_o.append(1e3 * (time.perf_counter() - t0))
            ours.append(m.duration)
            worst_o = max(worst_o, *m.peak_ratios().values())
            dur, q, v, acc, sec = ruckig_through_waypoints(path, cfg)
            theirs.append(dur)
            ms_r.append(1e3 * sec)
            worst_r = max(worst_r, _ratio(v, acc, cfg))
            dev_r = max(dev_r, path_deviation(dataclasses.replace(m, positions=q), path))
        lines.append(
            f"the time law (params.yaml, no separation bound): duration {np.median(ours):.2f} s "
            f"median, "
            f"{np.median(ms_o):.1f} ms median; worst peak / limit {worst_o:.3f}"
        )
        lines.append(
            f"Ruckig {ruckig.__version__ if hasattr(ruckig, '__version__') else ''} "
            f"rest-to-rest through the {paths[0].shape[0]} waypoints: duration "
            f"{np.median(theirs):.2f} s median ({np.median(np.array(theirs) / ours):.1f}x the "
            f"time law's), {np.median(ms_r):.1f} ms median; worst peak / limit {worst_r:.3f}; "
            f"max deviation from the polyline {dev_r * 1e3:.3f} mrad"
        )
        print("\n".join(lines[-2:]))
    head = (
        "# The time law: TOPP-RA settings, the separation bound, Ruckig "
        "(`benchmarks/bench_time_law.py`)\n\n"
        f"{len(paths)} test-split paths, machine {machine_specs()}."
        f" Rerun: `python benchmarks/bench_time_law.py --split {args.split} --n {args.n}`\n\n"
    )
    write_text_atomic(head + "".join(f"- {ln}\n" for ln in lines), "reports/time_law.md")


if __name__ == "__main__":
    main()
