"""The learned prior alone on the shifted scene families, several checkpoints side by side.

A quick screen of a lever of the prior (another training set, another student): each
``--checkpoint`` (repeatable) plans the same scenes of each family
(:mod:`hatraj.data.families`, drawn from ``--seed`` as ``benchmarks/shifted_scenes.py``
draws and caches them) with ``Planner.plan(fallback="none")``; every returned plan judged
again on the meshes (:func:`hatraj.evaluation.shifted.judge`). Per family and checkpoint:
strict success, on the hard scenes (the straight line start -> IK goal fails), the call's
median / p95 ms and the scenes it fails. ``benchmarks/shifted_scenes.py`` compares every
planner; this answers whether a checkpoint's prior plans more of them alone::

    python benchmarks/learned_alone.py --seed 131218 \\
        --checkpoint models/consistency-jerk.ckpt \\
        --checkpoint build/prior_levers/clear25/consistency-jerk.ckpt
"""

from __future__ import annotations

import argparse
import time

import torch

from harness import family_scenes, machine_specs, md_table, params_with, write_report
from hatraj.data.families import FAMILIES
from hatraj.evaluation.shifted import judge, line_ok, summarize_family
from hatraj.planner.planner import Planner


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=100, help="scenes per family")
    ap.add_argument("--seed", type=int, default=5150)
    ap.add_argument("--families", default=",".join(FAMILIES))
    ap.add_argument("--checkpoint", action="append", default=[], help="repeatable")
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("-S", dest="set", action="append", default=[], help="section.key=value")
    ap.add_argument("--threads", type=int, default=1, help="torch threads")
    ap.add_argument("--out", default="reports/levers/learned_alone")
    args = ap.parse_args()
    ckpts = args.checkpoint or ["models/consistency-jerk.ckpt"]
    torch.set_num_threads(args.threads)
    params = params_with(args.params, args.set)
    planners = {c: Planner.load(c, device="cpu", params=params) for c in ckpts}
    for p in planners.values():
        p.warm_up()
    col = next(iter(planners.values())).collision
    table, record = [], {}
    for fam in args.families.split(","):
        scenes = family_scenes(col, params, fam, args.n, args.seed)
        for ckpt, planner in planners.items():
            rows = []
            for i, s in enumerate(scenes):
                row = {
                    "scene_id": s.scene_id,
                    "line_ok": line_ok(planner, s, planner.solve_goal(s, i)),
                }
                t = time.perf_counter()
                res = planner.plan(s, seed=i, fallback="none")
                ms = 1e3 * (time.perf_counter() - t)
                row["learned alone"] = {**judge(planner, s, res), "ms": ms}
                rows.append(row)
            sm = summarize_family(rows, calls=("learned alone",))
            la = sm["learned_alone"]
            fails = [r["scene_id"] for r in rows if not r["learned alone"]["valid"]]
            record.setdefault(fam, {})[ckpt] = {**sm, "failures": fails}
            table.append([
                fam, f"`{ckpt}`", sm["scenes"], sm["hard"],
                f"{la['success_strict']} ({la['success_strict_hard']})",
                f"{la['time_ms_median']} / {la['time_ms_p95']}",
                ", ".join(f.rsplit("-", 1)[1] for f in fails) or "-",
            ])  # fmt: skip
            print(" | ".join(str(c) for c in table[-1]), flush=True)
    cmd = (
        f"python benchmarks/learned_alone.py --n {args.n} --seed {args.seed} --families "
        f"{args.families}" + "".join(f" --checkpoint {c}" for c in ckpts)
        + "".join(f" -S {x}" for x in args.set)
    )  # fmt: skip
    lines = [
        "# The learned prior alone, checkpoints side by side\n",
        f"`{cmd}` on {machine_specs()}, torch {torch.__version__}, CPU, {args.threads} "
        "thread(s). Strict success % (hard scenes in brackets: the straight line start -> IK "
        "goal fails), `Planner.plan(fallback=\"none\")`, judged again on the meshes.\n",
        *md_table(
            ["family", "checkpoint", "scenes", "hard", "learned alone % (hard)",
             "ms med / p95", "failed scenes"],
            table, right=2,
        ),
    ]  # fmt: skip
    write_report(args.out, lines, {"command": cmd, "families": record})
    print("\n".join(lines))


if __name__ == "__main__":
    main()
