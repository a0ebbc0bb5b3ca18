"""One planner setting against another, paired on the same shifted scenes and seeds.

Each scene is planned by planner A and planner B (params with the ``--a`` / ``--b``
``section.key=value`` overrides) one right after the other, the order alternating from one
scene to the next, so this machine's drift in speed (30-45 % between runs) falls on both
alike; a single run of each setting cannot measure a change of a few ms::

    python benchmarks/paired_setting.py --seed 221225 --n 100 \\
        --a planner.goal_alternatives_first=0 --b planner.goal_alternatives_first=1 \\
        --out reports/levers/goal_alternatives_first_221225

Reported per family and pooled: strict successes, fallback use, call time median / p95 /
mean (ms) of each setting, and the same over the calls that reached a given stage
(``--stage``, default ``other_goals``: where the settings differ).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
import torch

from harness import family_scenes, machine_specs, md_table, params_with, write_report
from hatraj.data.families import FAMILIES
from hatraj.planner.planner import Planner

_STAGES = ("other_goals", "correct", "refine", "fallback")  # recorded where a call reaches them


def _stats(rows: list[dict], arm: str, stage: str | None = None) -> dict:
    sel = [r[arm] for r in rows if stage is None or r[arm]["stages"].get(stage, False)]
    ms = np.array([r["ms"] for r in sel])
    return {
        "calls": len(sel),
        "strict": sum(r["strict"] for r in sel),
        "fallback": sum(r["fallback"] for r in sel),
        "median": float(np.median(ms)) if len(ms) else None,
        "p95": float(np.percentile(ms, 95)) if len(ms) else None,
        "mean": float(ms.mean()) if len(ms) else None,
    }


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    ap.add_argument("--n", type=int, default=100, help="scenes per family")
    ap.add_argument("--seed", type=int, required=True, help="the families' draw")
    ap.add_argument("--families", default=",".join(FAMILIES))
    ap.add_argument("--checkpoint", default="models/consistency-jerk.ckpt")
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--a", action="append", default=[], help="section.key=value of setting A")
    ap.add_argument("--b", action="append", default=[], help="section.key=value of setting B")
    ap.add_argument("--fallback", default="rrtconnect", choices=["rrtconnect", "none"])
    ap.add_argument(
        "--sampler",
        default="consistency",
        choices=["consistency", "rrtconnect"],
        help="rrtconnect: the classical planner alone (the same IK, checks and time law)",
    )
    ap.add_argument("--stage", default="other_goals", help="also report the calls reaching it")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (0: torch's default)")
    ap.add_argument("--out", required=True, help="report stem (.md and .json)")
    args = ap.parse_args()
    if not args.a and not args.b:
        ap.error("--a and --b: give at least one section.key=value that differs")
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    arms = {
        "A": Planner.load(args.checkpoint, device="cpu", params=params_with(args.params, args.a)),
        "B": Planner.load(args.checkpoint, device="cpu", params=params_with(args.params, args.b)),
    }
    reached: set[str] = set()
    for pl in arms.values():  # which stages a call reached (the stage methods, recorded)
        for stage in _STAGES:
            method = getattr(pl, f"_{stage}_stage")

            def hook(*a, _m=method, _s=stage, **k):
                reached.add(_s)
                return _m(*a, **k)

            setattr(pl, f"_{stage}_stage", hook)
    families = [f for f in args.families.split(",") if f]
    scenes = {f: family_scenes(arms["A"].collision, arms["A"].params, f, args.n, args.seed)
              for f in families}  # fmt: skip
    warm = scenes[families[0]][:3]
    for pl in arms.values():
        for s in warm:
            pl.plan(s, seed=0, fallback=args.fallback, sampler=args.sampler)
    rows: dict[str, list[dict]] = {f: [] for f in families}
    k = 0
    for fam in families:
        for i, s in enumerate(scenes[fam]):
            row: dict = {"scene_id": s.scene_id}
            for arm in ("A", "B") if k % 2 == 0 else ("B", "A"):
                reached.clear()
                r = arms[arm].plan(s, seed=i, fallback=args.fallback, sampler=args.sampler)
                row[arm] = {
                    "ms": r.timing_ms["total"],
                    "strict": bool(r.success_strict),
                    "fallback": bool(r.fallback_used),
                    "stages": {st: st in reached for st in _STAGES},
                }
            rows[fam].append(row)
            k += 1
            print(f"\r{fam} {i + 1}/{len(scenes[fam])}", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    pooled = [r for f in families for r in rows[f]]
    groups = [(f, rows[f]) for f in families] + [("pooled", pooled)]
    summary = {
        name: {arm: {"all": _stats(rs, arm), args.stage: _stats(rs, arm, args.stage)}
               for arm in ("A", "B")}
        for name, rs in groups
    }  # fmt: skip

    def cell(s: dict) -> str:
        if not s["calls"]:
            return "-"
        return f"{s['median']:.1f} / {s['p95']:.1f} / {s['mean']:.1f}"

    command = "python " + " ".join(sys.argv)
    lines = [
        f"# Paired: {' '.join(args.a) or '(params)'} (A) vs {' '.join(args.b) or '(params)'} (B)",
        "",
        f"`{command}` on {machine_specs()}, torch {torch.__version__}, CPU, "
        f"{args.threads or 'default'} torch thread(s); fallback {args.fallback}; each scene "
        "planned by A and B back to back (the order alternating), the same seed.",
        "",
    ]
    header = ["family", "scenes", "strict A", "strict B", "fallback A", "fallback B",
              "A ms med / p95 / mean", "B ms med / p95 / mean", f"reaching {args.stage} (A / B)",
              "A ms there", "B ms there"]  # fmt: skip
    table = []
    for name, _ in groups:
        a, b = summary[name]["A"], summary[name]["B"]
        table.append([
            name, a["all"]["calls"], a["all"]["strict"], b["all"]["strict"],
            a["all"]["fallback"], b["all"]["fallback"], cell(a["all"]), cell(b["all"]),
            f"{a[args.stage]['calls']} / {b[args.stage]['calls']}", cell(a[args.stage]),
            cell(b[args.stage]),
        ])  # fmt: skip
    lines += md_table(header, table)
    record = {"command": command, "machine": machine_specs(), "a": args.a, "b": args.b,
              "summary": summary, "per_scene": rows}  # fmt: skip
    write_report(args.out, lines, record)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
