"""Every planner side by side on scene families the model was never trained on.

Per family (:mod:`hatraj.data.families`: ``nominal`` = the data's distribution with a fresh
seed, ``wide``, ``seated``, ``clutter``, ``near_start``), ``--n`` scenes drawn from ``--seed``
(not ``generate.seed``), each planned by, in turn on the same scene:

- *line*: the straight joint line start -> IK goal (``T`` waypoints), the strict check;
- *learned alone*: ``Planner.plan(fallback="none")`` (the anytime call without RRTConnect);
- *RRTConnect alone*: ``Planner.plan(sampler="rrtconnect")`` (same IK, checks, time law);
- *default*: ``Planner.plan()`` (``planner:`` as in params.yaml);

and the learned prior's first batch checked exhaustively (``planner.first_candidates``
candidates, no deadline): candidate pass rate, success@1, success@8. Every returned plan is
judged again: its trajectory and executed positions by the strict verdict on the meshes,
the motion against the velocity / acceleration / jerk limits. *Hard*: the scenes whose line
fails. A default-call failure is named *also RRTConnect@10 s* when RRTConnect with a 10 s
budget from the same start to the same IK goal fails too. Times are each call's wall time.
``--busy``: a second process spins one core for the whole run.

    python benchmarks/shifted_scenes.py --n 100 --seed 5150 --busy
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

from harness import family_scenes, machine_specs
from hatraj.core.config import apply_overrides, check_params, load_params
from hatraj.core.io import write_json_atomic, write_text_atomic
from hatraj.data.families import FAMILIES
from hatraj.evaluation.shifted import CALLS, call_key, plan_family, summarize_family
from hatraj.planner.planner import Planner
from hatraj.robot.boundary import boundary_of


def _pct(xs) -> float | None:
    xs = list(xs)
    return round(100.0 * float(np.mean(xs)), 1) if xs else None


def _first_batch(planner: Planner, scene, seed: int) -> dict:
    """The learned prior's first batch, every candidate checked (no refinement)."""
    n = planner.planner_cfg.first_candidates
    r = planner.plan(
        scene, n_candidates=n, seed=seed, anytime=False, full_check=True, timed=False,
        refine=False, fallback="none",
    )  # fmt: skip
    if r.selection is None or r.selection.n == 0:
        return {"pass_rate": 0.0, "at1": False, "at_n": False}
    strict = r.selection.strict
    return {"pass_rate": float(strict.mean()), "at1": bool(strict[0]), "at_n": bool(strict.any())}


def _summary(rows: list[dict]) -> dict:
    """:func:`summarize_family` plus the first batch's rates, each call's stage medians, what
    the learned prior's misses hit and the default call's failures."""
    out = summarize_family(rows)
    out.update(
        pass_rate=_pct(r["batch"]["pass_rate"] for r in rows),
        success_at_1=_pct(r["batch"]["at1"] for r in rows),
        success_at_n=_pct(r["batch"]["at_n"] for r in rows),
    )
    stages = ("ik", "sampling", "checks", "correction", "refinement", "fallback", "time_law")
    for name in CALLS:
        out[call_key(name)]["stage_ms_median"] = {
            k: round(float(np.median([r[name]["stages"].get(k, 0.0) for r in rows])), 2)
            for k in stages
        }
    why: dict[str, int] = {}  # what the learned prior's misses hit
    for r in rows:
        if not r["learned alone"]["valid"]:
            m = re.search(
                r": ([\w]+\|[\w]+(?: \d+)?) at (-?[\d.]+) mm", r["learned alone"]["failure"] or ""
            )
            key = (
                f"{boundary_of(m.group(1))} ({'contact' if float(m.group(2)) <= 0 else 'margin'})"
                if m
                else "other"
            )
            why[key] = why.get(key, 0) + 1
    out["learned_misses"] = dict(sorted(why.items()))
    fails = [r for r in rows if not r["default"]["valid"]]
    out["default_failures"] = [
        {"scene_id": r["scene_id"], "failure": r["default"]["failure"], "rrt10s": r["rrt10s"]}
        for r in fails
    ]
    out["default_failures_unexplained"] = int(sum(r["rrt10s"] for r in fails))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=100, help="scenes per family")
    ap.add_argument("--seed", type=int, default=5150, help="a seed never used before")
    ap.add_argument("--families", default=",".join(FAMILIES))
    ap.add_argument("--checkpoint", default="models/consistency-jerk.ckpt")
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--deadline-ms", type=float, default=None, help="default planner.deadline_ms")
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    ap.add_argument("--busy", action="store_true", help="spin one core in a second process")
    ap.add_argument("-S", dest="set", action="append", default=[], help="section.key=value")
    ap.add_argument(
        "--out", default=None, help="report path without suffix (reports/shifted_scenes_SEED)"
    )
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    params = check_params(apply_overrides(load_params(args.params), args.set))
    if args.deadline_ms is not None:
        params = dataclasses.replace(
            params, planner=dataclasses.replace(params.planner, deadline_ms=args.deadline_ms)
        )
    planner = Planner.load(args.checkpoint, device="cpu", params=params)
    col = planner.collision
    rrt10 = Planner(
        planner.consistency,
        planner.diffusion,
        col,
        dataclasses.replace(
            planner.params,
            evaluate=dataclasses.replace(planner.params.evaluate, rrtconnect_iterations=10**7),
        ),
    )
    spinner = None
    if args.busy:
        spinner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    results: dict[str, dict] = {}
    per_scene: dict[str, list[dict]] = {}
    try:
        for fam in args.families.split(","):
            t0 = time.perf_counter()
            scenes = family_scenes(col, planner.params, fam, args.n, args.seed)
            print(f"[{fam}] {len(scenes)} scenes drawn in {time.perf_counter() - t0:.0f} s")

            def more(i: int, s, row: dict) -> None:
                row["batch"] = _first_batch(planner, s, i)
                row["rrt10s"] = None
                if not row["default"]["valid"]:
                    r10 = rrt10.plan(s, sampler="rrtconnect", seed=i, deadline_ms=10000.0)
                    row["rrt10s"] = bool(r10.success_strict)

            def shown(done: int, total: int, fam: str = fam) -> None:
                if done % 20 == 0:
                    print(f"[{fam}] {done}/{total}", flush=True)

            rows = plan_family(planner, scenes, progress=shown, extra=more)
            per_scene[fam] = rows
            results[fam] = _summary(rows)
            calls = {call_key(c): results[fam][call_key(c)] for c in CALLS}
            print(json.dumps({fam: calls}, indent=None), flush=True)
    finally:
        if spinner is not None:
            spinner.kill()
    machine = f"{machine_specs()}, torch {torch.__version__}, CPU"
    cmd = (
        f"python benchmarks/shifted_scenes.py --n {args.n} --seed {args.seed} --families "
        f"{args.families} --checkpoint {args.checkpoint}"
        + (f" --deadline-ms {args.deadline_ms:g}" if args.deadline_ms is not None else "")
        + (" --busy" if args.busy else "")
        + "".join(f" -S {x}" for x in args.set)
    )
    out = Path(args.out or f"reports/shifted_scenes_{args.seed}{'_busy' if args.busy else ''}")
    write_json_atomic(
        {"command": cmd, "machine": machine, "families": results, "per_scene": per_scene},
        out.with_suffix(".json"),
    )
    lines = [
        "# Every planner on shifted scene families\n",
        f"`{cmd}` on {machine}{' with one core busy' if args.busy else ''}; deadline "
        f"{planner.planner_cfg.deadline_ms:g} ms. Strict = returned, and the trajectory and "
        "its executed positions pass the strict verdict on the meshes. Hard = the straight "
        "joint line start -> IK goal fails it. pass / @1 / @8: the learned first batch, "
        "every candidate checked.\n",
        "| family | scenes | hard | line % | learned alone % (hard) | RRTConnect alone % "
        "(hard) | default % (hard) | fallback % | pass % | @1 % | @8 % | learned ms med / p95 "
        "| RRTConnect ms med / p95 | default ms med / p95 | rejected by meshes | failures "
        "RRTConnect@10 s solves |",
        "|---|" + "---:|" * 15,
    ]
    for fam, r in results.items():
        la, rc, df = (r[call_key(c)] for c in CALLS)

        def pct(c: dict) -> str:
            return f"{c['success_strict']} ({c['success_strict_hard']})"

        def ms(c: dict) -> str:
            return f"{c['time_ms_median']} / {c['time_ms_p95']}"

        lines.append(
            f"| {fam} | {r['scenes']} | {r['hard']} | {r['line']} | {pct(la)} | {pct(rc)} | "
            f"{pct(df)} | {df['fallback']} | {r['pass_rate']} | {r['success_at_1']} | "
            f"{r['success_at_n']} | {ms(la)} | {ms(rc)} | {ms(df)} | "
            f"{sum(c['rejected_by_meshes'] for c in (la, rc, df))} | "
            f"{r['default_failures_unexplained']} of {len(r['default_failures'])} |"
        )
    lines.append(
        "\nWhat the learned prior's misses hit (the best candidate's first failing pair):\n"
    )
    for fam, r in results.items():
        lines.append(
            f"- {fam}: "
            + (", ".join(f"{k} {v}" for k, v in r["learned_misses"].items()) or "none")
        )
    lines.append("\nDefault-call failures (RRTConnect@10 s: whether it plans the scene):\n")
    for fam, r in results.items():
        for f in r["default_failures"]:
            lines.append(
                f"- {fam} `{f['scene_id']}` (RRTConnect@10 s {f['rrt10s']}): {f['failure']}"
            )
    write_text_atomic("\n".join(lines) + "\n", out.with_suffix(".md"))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
