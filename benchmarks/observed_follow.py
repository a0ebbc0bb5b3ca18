"""The closed loop through a body tracker: moving scenes followed with the exact human
(the planner sees the truth), through the observer with its Kalman filter, and through the
observer's raw latest frame (``observation:``, ``-S`` to set noise / latency / rate), every
run judged against the true human: success, contacts, the smallest true separation, replan
time p50 / p95.

    python benchmarks/observed_follow.py --n 10 --seed 9191
    python benchmarks/observed_follow.py --n 10 --seed 9191 -S observation.noise_m=0.04
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from harness import add_run_args, machine_specs, md_table, params_with, write_report
from hatraj.data.moving import draw_moving_scenes
from hatraj.evaluation.follow import follow_scene
from hatraj.planner.planner import Planner


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=10)
    ap.add_argument("--seed", type=int, default=9191, help="a seed never used before")
    add_run_args(ap, "reports/observed_follow")
    args = ap.parse_args()
    params = params_with(args.params, args.set)
    planner = Planner.load(args.checkpoint, device="cpu", params=params)
    scenes = draw_moving_scenes(
        planner.collision, params.scene, params.moving, args.n, args.seed, ik_cfg=params.ik
    )
    obs = params.observation
    ways = {
        "exact human": None,
        "tracker + Kalman": dataclasses.replace(obs, filter="kalman"),
        "tracker, raw frame": dataclasses.replace(obs, filter="none"),
    }
    summary, rows = {}, []
    for name, cfg in ways.items():
        runs = [follow_scene(planner, s, observe=cfg) for s in scenes]
        ms = [r["ms"] for run in runs for r in run["replans"]]
        summary[name] = {
            "success": 100.0 * float(np.mean([r["success"] for r in runs])),
            "contacts": int(sum(r["contacts"] for r in runs)),
            "min_separation_m": float(min(r["min_separation_m"] for r in runs)),
            "replan_ms_p50": float(np.percentile(ms, 50)),
            "replan_ms_p95": float(np.percentile(ms, 95)),
        }
        rows += [
            {"way": name, "scene_id": r["scene_id"], "success": r["success"],
             "contacts": r["contacts"], "min_separation_m": r["min_separation_m"]}
            for r in runs
        ]  # fmt: skip
        print(name, summary[name], flush=True)
    cmd = f"python benchmarks/observed_follow.py --n {args.n} --seed {args.seed}"
    cmd += "".join(f" -S {x}" for x in args.set)
    lines = [
        "# The closed loop through a body tracker\n",
        f"`{cmd}` on {machine_specs()}, CPU; observation: rate {obs.rate_hz:g} Hz, latency "
        f"{1e3 * obs.latency_s:g} ms, noise {1e2 * obs.noise_m:g} cm, dropout "
        f"{100 * obs.dropout:g} %. Every run judged against the true human.\n",
        *md_table(
            ["planner sees", "success %", "contacts", "smallest true separation m",
             "replan ms p50 / p95"],
            [[k, f"{v['success']:.0f}", v["contacts"], f"{v['min_separation_m']:.3f}",
              f"{v['replan_ms_p50']:.0f} / {v['replan_ms_p95']:.0f}"]
             for k, v in summary.items()],
        ),
    ]  # fmt: skip
    write_report(args.out, lines, {"command": cmd, "summary": summary, "rows": rows})
    print("\n".join(lines))


if __name__ == "__main__":
    main()
