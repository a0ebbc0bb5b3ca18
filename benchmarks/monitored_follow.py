"""``hatraj follow`` three ways on the same scenes: the motions timed with today's worst-case
separation bound (the human untracked, approaching at ``execution.human_speed``), timed
within the robot's limits only with no monitor (*no bound*, not a safe cell: the reference
for speed), and a monitored cell (``hatraj follow --monitor``: limits-only motions played
under the online ISO/TS 15066 monitor from the tracked human, ``monitor:``).

Static scenes (a person who holds still: ``--family``, ``hatraj.data.families``) and moving
ones (``hatraj scenes --moving``), each judged on the meshes against the true human:
success, contacts; the handover (s from the first command to at rest at the goal; moving
scenes: the arrival after the reach ends); replan p50 / p95; for the monitored cell the
smallest ``separation - protective`` over the ticks where the robot moves (capsules), and the
executed motion's largest velocity / acceleration / jerk over the limits (finite
differences). ``--ways`` / ``--kinds`` pick some of the three ways and the two scene sets
(a monitor lever: ``--ways monitored -S monitor.lookahead_s=0.2``). Run alone::

    python benchmarks/monitored_follow.py --n 20 --seed 8383
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from harness import add_run_args, machine_specs, md_table, params_with, write_report
from hatraj.data.families import draw_family
from hatraj.data.moving import draw_moving_scenes
from hatraj.evaluation.follow import follow_scene
from hatraj.planner.planner import Planner

_MOVING = 1e-3  # rad/s: a joint speed above this counts as moving


def _peaks(q: np.ndarray, ex, rate: float) -> np.ndarray:
    v = np.diff(q, axis=0) * rate
    a = np.diff(v, axis=0) * rate
    j = np.diff(a, axis=0) * rate
    lims = (ex.velocity_limits, ex.acceleration_limits, ex.jerk_limits)
    return np.array([np.max(np.abs(x) / np.asarray(lim)) for x, lim in zip((v, a, j), lims)])


def _row(run: dict, scene, ex) -> dict:
    rate = ex.rate_hz
    v = np.abs(np.asarray(run["executed"]["velocities"])).max(1)
    idx = np.nonzero(v > _MOVING)[0]
    first, last = (idx[0], idx[-1] + 1) if len(idx) else (0, 0)
    out = {
        "scene_id": run["scene_id"],
        "success": run["success"],
        "contacts": run["contacts"],
        "min_separation_m": run["min_separation_m"],
        "handover_s": (last - first) / rate,
        "arrival_after_reach_s": last / rate - scene.end_time,
        "replan_ms": [r["ms"] for r in run["replans"]],
        "peaks": _peaks(np.asarray(run["executed"]["positions"]), ex, rate).tolist(),
    }
    if "monitor" in run:
        m = run["monitor"]
        sep = np.array([np.inf if d is None else d for d in m["separation"]])
        gap = sep - np.asarray(m["protective"])
        moving = v > 1e-6
        out["min_margin_moving_m"] = float(gap[moving].min()) if moving.any() else np.inf
        out["ticks_below_at_rest"] = int(((gap < 0) & ~moving).sum())
        # the ticks below while moving, by cause: the human's own share of S_p (its speed
        # over T_r + T_s, C, Z) beyond the separation (a robot at rest there would be inside
        # too), and whether the monitor was braking (override falling, or a stop commanded)
        if "v_human" in m:
            ts = np.asarray(m.get("stopping_time", [ex.stopping_time] * len(gap)))
            own = np.asarray(m["v_human"]) * (ex.reaction_time + ts)
            own += ex.intrusion + ex.uncertainty
            below = (gap < 0) & moving
            braking = (np.asarray(m["override_rate"]) < 0) | np.asarray(m["stop"], bool)
            out["ticks_below_moving"] = int(below.sum())
            out["ticks_below_human_share"] = int((below & (sep < own)).sum())
            out["ticks_below_not_braking"] = int((below & ~braking).sum())
            out["ticks_below_robot_share_not_braking"] = int(
                (below & (sep >= own) & ~braking).sum()
            )
        out["min_override"] = float(min(m["override"]))
    return out


def _cell(xs: list[float]) -> str:
    return f"{np.median(xs):.2f} / {np.percentile(xs, 95):.2f}" if xs else "-"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=20, help="static scenes and moving scenes each")
    ap.add_argument("--seed", type=int, default=8383, help="a seed never used before")
    ap.add_argument("--family", default="nominal")
    ap.add_argument("--ways", default="worst-case,no-bound,monitored", help="of these three")
    ap.add_argument("--kinds", default="static,moving", help="scene sets: static, moving")
    add_run_args(ap, "reports/monitored_follow")
    args = ap.parse_args()
    params = params_with(args.params, args.set)
    bound = Planner.load(args.checkpoint, device="cpu", params=params)
    free_params = params_with(args.params, [*args.set, "execution.separation=false"])
    free = Planner.load(args.checkpoint, device="cpu", params=free_params)
    ex = bound.exec_cfg
    draws = {
        "static": lambda: draw_family(bound.collision, params, args.family, args.n, args.seed),
        "moving": lambda: draw_moving_scenes(
            bound.collision, params.scene, params.moving, args.n, args.seed, ik_cfg=params.ik
        ),
    }
    sets = {k: draws[k]() for k in args.kinds.split(",")}
    every = {
        "worst-case": ("worst-case bound", (bound, None)),
        "no-bound": ("no bound (no monitor)", (free, None)),
        "monitored": ("monitored", (bound, params.monitor)),
    }
    ways = dict(every[w] for w in args.ways.split(","))
    rows: list[dict] = []
    for kind, scenes in sets.items():
        for way, (planner, mon) in ways.items():
            t0 = time.perf_counter()
            for s in scenes:
                run = follow_scene(planner, s, "replan", monitor=mon)
                rows.append({"scenes": kind, "way": way, **_row(run, s, ex)})
            print(f"{kind} / {way}: {time.perf_counter() - t0:.0f} s", flush=True)
    table = []
    summary = {}
    for kind in sets:
        for way in ways:
            rs = [r for r in rows if r["scenes"] == kind and r["way"] == way]
            ok = [r for r in rs if r["success"]]
            ms = [x for r in rs for x in r["replan_ms"]]
            key = "handover_s" if kind == "static" else "arrival_after_reach_s"
            peaks = np.max([r["peaks"] for r in rs], axis=0)
            margin = [r["min_margin_moving_m"] for r in rs if "min_margin_moving_m" in r]
            s = {
                "scenes": len(rs),
                "success": 100.0 * len(ok) / max(len(rs), 1),
                "contacts": int(sum(r["contacts"] for r in rs)),
                "min_separation_m": float(min(r["min_separation_m"] for r in rs)),
                "time_s_median": float(np.median([r[key] for r in ok])) if ok else None,
                "time_s_p95": float(np.percentile([r[key] for r in ok], 95)) if ok else None,
                "replan_ms_p50": float(np.percentile(ms, 50)),
                "replan_ms_p95": float(np.percentile(ms, 95)),
                "peaks": peaks.tolist(),
                "min_margin_moving_m": float(min(margin)) if margin else None,
            }
            for k in ("ticks_below_moving", "ticks_below_human_share", "ticks_below_not_braking",
                      "ticks_below_robot_share_not_braking"):  # fmt: skip
                if any(k in r for r in rs):
                    s[k] = int(sum(r.get(k, 0) for r in rs))
            summary[f"{kind} / {way}"] = s
            table.append([
                kind, way, len(rs), f"{s['success']:.0f}", s["contacts"],
                f"{1e3 * s['min_separation_m']:.0f}", _cell([r[key] for r in ok]),
                f"{s['replan_ms_p50']:.0f} / {s['replan_ms_p95']:.0f}",
                " / ".join(f"{p:.2f}" for p in peaks),
                "-" if not margin else f"{1e3 * min(margin):.1f}",
            ])  # fmt: skip
            print(table[-1], flush=True)
    cmd = f"python benchmarks/monitored_follow.py --n {args.n} --seed {args.seed}"
    cmd += f" --family {args.family}" + "".join(f" -S {x}" for x in args.set)
    if args.ways != "worst-case,no-bound,monitored":
        cmd += f" --ways {args.ways}"
    if args.kinds != "static,moving":
        cmd += f" --kinds {args.kinds}"
    lines = [
        "# Handover under online separation monitoring, side by side on the same scenes\n",
        f"`{cmd}` on {machine_specs()}, torch {torch.__version__}, CPU; checkpoint "
        f"`{args.checkpoint}`. Time: static scenes the handover (first command to at rest "
        "at the goal), moving scenes the arrival after the reach ends (s, median / p95 of "
        "the successes). Margin: the smallest separation minus the protective distance over "
        "the ticks where the robot moves (capsules, the tracked human). Peaks: the executed "
        "motion's largest velocity / acceleration / jerk over the limits (finite "
        "differences). *No bound* is no safe cell: the speed reference.\n",
        *md_table(
            ["scenes", "way", "n", "success %", "contacts", "min separation mm",
             "time s med / p95", "replan ms p50 / p95", "peaks v / a / j", "margin mm"],
            table, right=2,
        ),
    ]  # fmt: skip
    causes = [
        f"- {key}: {v['ticks_below_moving']} ticks below the protective distance while moving; "
        f"at {v['ticks_below_human_share']} the human's own share (its speed over T_r + T_s, "
        f"C and Z) exceeds the separation (a robot at rest there would be inside too); "
        f"{v['ticks_below_not_braking']} without the monitor braking, "
        f"{v['ticks_below_robot_share_not_braking']} of them where the robot's share decides"
        for key, v in summary.items()
        if "ticks_below_moving" in v
    ]
    if causes:
        lines += ["", "Ticks below the protective distance, by cause (monitored runs):", ""]
        lines += causes
    write_report(args.out, lines, {"command": cmd, "summary": summary, "rows": rows})
    print("\n".join(lines))


if __name__ == "__main__":
    main()
