"""Handover time on static scenes (a person who holds still), three ways side by side on the
same planned paths:

- *worst-case bound*: the motion the planner returns today (the time law with the
  speed-and-separation bound at ``execution.human_speed`` toward the robot everywhere, and
  the collaborative floor);
- *no bound*: the same path timed within the robot's limits only (``execution.separation:
  false``);
- *monitored*: the no-bound motion played under the online monitor
  (:mod:`hatraj.execution.monitor`) with the tracked, still person: the time from the first
  command to at rest at the goal, the smallest margin ``separation - protective`` over the
  ticks (capsules), and the executed motion's peak velocity / acceleration / jerk over the
  limits (finite differences).

Scenes: ``--family`` (``hatraj.data.families``) drawn from ``--seed``. Run alone::

    python benchmarks/handover.py --n 40 --seed 8181
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from harness import add_run_args, machine_specs, md_table, params_with, write_report
from hatraj.data.families import draw_family
from hatraj.execution.monitor import SeparationMonitor, play_monitored
from hatraj.execution.time_law import timed_motion
from hatraj.planner.planner import Planner


def _peaks(q: np.ndarray, ex, rate: float) -> tuple[float, float, float]:
    v = np.diff(q, axis=0) * rate
    a = np.diff(v, axis=0) * rate
    j = np.diff(a, axis=0) * rate
    return tuple(  # type: ignore[return-value]
        float(np.max(np.abs(x) / np.asarray(lim))) if len(x) else 0.0
        for x, lim in (
            (v, ex.velocity_limits),
            (a, ex.acceleration_limits),
            (j, ex.jerk_limits),
        )
    )


def _stats(xs: list[float]) -> str:
    if not xs:
        return "-"
    return f"{np.median(xs):.2f} / {np.percentile(xs, 95):.2f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=40)
    ap.add_argument("--seed", type=int, default=8181, help="a seed never used before")
    ap.add_argument("--family", default="nominal")
    add_run_args(ap, "reports/handover")
    args = ap.parse_args()
    params = params_with(args.params, args.set)
    planner = Planner.load(args.checkpoint, device="cpu", params=params)
    col, ex = planner.collision, planner.exec_cfg
    free = dataclasses.replace(ex, separation=False)
    monitor = SeparationMonitor(col, ex, params.monitor)
    t0 = time.perf_counter()
    scenes = draw_family(col, params, args.family, args.n, args.seed)
    print(f"{len(scenes)} scenes drawn in {time.perf_counter() - t0:.0f} s", flush=True)
    rows = []
    for k, scene in enumerate(scenes):
        r = planner.plan(scene, seed=k)
        if r.trajectory is None or r.motion is None:
            rows.append({"scene_id": scene.scene_id, "planned": False})
            continue
        fast, why = timed_motion(col, r.trajectory, scene.capsules, free)
        row = {"scene_id": scene.scene_id, "planned": True, "bound_s": r.motion.duration}
        if fast is None:
            row.update(no_bound_s=None, failure=why)
            rows.append(row)
            continue
        ticks_t0 = time.perf_counter()
        out, ticks = play_monitored(fast, lambda t, c=scene.capsules: c, monitor, 60.0)
        arrived = bool(out["tau"][-1] >= fast.duration - 1e-9)
        env = col.fast.distances(r.trajectory, scene.capsules, 10.0)[0]
        env = env.reshape(len(r.trajectory), -1).min(-1)
        row.update(
            goal_separation_m=float(env[-1]),
            path_separation_m=float(env.min()),
            no_bound_s=fast.duration,
            monitored_s=float(out["time_from_start"][-1]) if arrived else None,
            margin_m=float(min(t.separation - t.protective for t in ticks)),
            min_override=float(min(t.s for t in ticks)),
            stops=int(sum(t.stop for t in ticks)),
            peaks=_peaks(out["positions"], ex, fast.rate_hz),
            monitor_us_per_tick=1e6 * (time.perf_counter() - ticks_t0) / len(ticks),
        )
        rows.append(row)
        if (k + 1) % 10 == 0:
            print(f"{k + 1}/{len(scenes)}", flush=True)
    ok = [r for r in rows if r.get("monitored_s") is not None]
    peaks = np.array([r["peaks"] for r in ok]) if ok else np.zeros((0, 3))
    summary = {
        "scenes": len(rows),
        "planned": sum(r["planned"] for r in rows),
        "arrived_monitored": len(ok),
        "bound_s": _stats([r["bound_s"] for r in rows if r.get("bound_s")]),
        "no_bound_s": _stats([r["no_bound_s"] for r in rows if r.get("no_bound_s")]),
        "monitored_s": _stats([r["monitored_s"] for r in ok]),
        "min_margin_m": min((r["margin_m"] for r in ok), default=None),
        # why a planned scene never arrives: its path (or goal) within C + Z of the person
        "not_arrived_path_goal_separation_m": sorted(
            (round(r["path_separation_m"], 4), round(r["goal_separation_m"], 4))
            for r in rows
            if r.get("no_bound_s") and r.get("monitored_s") is None
        ),
        "peak_ratios": peaks.max(0).round(3).tolist() if len(peaks) else None,
        "monitor_us_per_tick": _stats([r["monitor_us_per_tick"] for r in ok]),
    }
    cmd = f"python benchmarks/handover.py --n {args.n} --seed {args.seed} --family {args.family}"
    cmd += "".join(f" -S {x}" for x in args.set)
    lines = [
        "# Handover time on static scenes: worst-case bound, no bound, monitored\n",
        f"`{cmd}` on {machine_specs()}, CPU; checkpoint `{args.checkpoint}`. Times: the motion "
        "from its first command to at rest at the goal (s, median / p95; monitored: of the "
        "scenes that arrive within 60 s). Monitored: the "
        "no-bound motion under the online monitor with the tracked, still person; margin = "
        "the smallest separation minus the protective distance over every tick (capsules); "
        "peaks: the executed motion's largest velocity / acceleration / jerk over the limits "
        "(finite differences).\n",
        *md_table(
            [
                "scenes",
                "planned",
                "arrived (monitored)",
                "worst-case bound s",
                "no bound s",
                "monitored s",
                "min margin m",
                "peaks v / a / j",
                "monitor us per tick",
            ],
            [
                [
                    summary["scenes"],
                    summary["planned"],
                    summary["arrived_monitored"],
                    summary["bound_s"],
                    summary["no_bound_s"],
                    summary["monitored_s"],
                    f"{summary['min_margin_m']:.3f}"
                    if summary["min_margin_m"] is not None
                    else "-",
                    " / ".join(f"{x:.2f}" for x in summary["peak_ratios"] or []),
                    summary["monitor_us_per_tick"],
                ]
            ],
            right=0,
        ),
    ]
    write_report(args.out, lines, {"command": cmd, "summary": summary, "rows": rows})
    print("\n".join(lines))


if __name__ == "__main__":
    main()
