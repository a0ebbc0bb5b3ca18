"""The trained planner on scenes it has never seen, through the user's command line.

Draws ``--n`` scenes with ``hatraj scenes`` (the dataset's distribution and filter: a valid
start and a goal with a valid IK solution; a seed other than ``generate.seed``), plans them
with ``hatraj plan`` (the default call, and ``--fallback none``: the learned planner
alone), and judges every returned trajectory again on the
exact meshes (the project's strict verdict). On the same scenes: RRTConnect + shortcut with
the same IK goal and the same checks (the evaluate stage's baseline), and the *hard subset*
where the straight joint line start -> IK goal fails the strict check. Also draws
``--raw`` scenes (any goal) to report the share whose goal has a valid IK solution.
Writes ``reports/novel_scenes.md`` / ``.json``. Usage::

    python benchmarks/novel_scenes.py --n 100 --seed 1 --checkpoint models/consistency-jerk.ckpt
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from harness import machine_specs
from hatraj.core.config import check_params, load_params
from hatraj.core.io import write_json_atomic, write_text_atomic
from hatraj.data.ompl_planning import seed_ompl
from hatraj.data.scene import load_scenes
from hatraj.evaluation.evaluate import params_baseline
from hatraj.robot.factory import make_collision_model

VARIANTS = {"hatraj plan": [], "hatraj plan --fallback none": ["--fallback", "none"]}


def _pct(xs: list[bool]) -> float | None:
    return 100.0 * float(np.mean(xs)) if xs else None


def _f(v: float | None) -> str:
    return "-" if v is None else f"{v:.0f}"


def _judge(collision, s, r: dict, base: dict) -> dict:
    """One result line judged again: the trajectory and its executed positions on the
    meshes, the motion's largest peak / limit (finite differences for the jerk)."""
    traj = r["trajectory"]
    exact_ok, peak = None, None
    if traj is not None:
        t = np.asarray(traj, float)[None]
        exact_ok = bool(collision.trajectories_verdict(t, s.capsules)[0] < 0)
        mo = r["motion"]
        q = np.asarray(mo["positions"], float)
        exact_ok = exact_ok and bool(collision.trajectories_verdict(q[None], s.capsules)[0] < 0)
        rate = float(mo["rate_hz"])
        acc = np.asarray(mo["accelerations"], float)
        peak = max(
            float((np.abs(np.asarray(mo["velocities"])) / mo["limits"]["velocity"]).max()),
            float((np.abs(acc) / mo["limits"]["acceleration"]).max()),
            float((np.abs(np.diff(acc, axis=0) * rate) / mo["limits"]["jerk"]).max())
            if len(acc) > 1
            else 0.0,
        )
    return {
        "scene_id": s.scene_id,
        "no_goal": str(r.get("failure") or "").startswith("IK found no valid goal"),
        "planned": traj is not None,
        "fallback": bool(r.get("fallback_used")),
        "returned_exact_ok": exact_ok,
        "motion_peak_ratio": peak,
        **base,
        "ms": float(r["inference_ms"]),
        "failure": r.get("failure"),
    }


def _summary(per: list[dict], code: int) -> dict:
    hard = [p for p in per if not p["line_ok"]]
    ms = np.array([p["ms"] for p in per], float)
    return {
        "exit_code": code,
        "no_goal_pct": _pct([p["no_goal"] for p in per]),
        "success_strict": _pct([p["planned"] for p in per]),
        "success_strict_hard": _pct([p["planned"] for p in hard]),
        "fallback_pct": _pct([p["fallback"] for p in per]),
        "returned": int(sum(p["planned"] for p in per)),
        "returned_rejected_by_meshes": int(sum(p["returned_exact_ok"] is False for p in per)),
        "motion_peak_ratio_max": max(
            (p["motion_peak_ratio"] for p in per if p["motion_peak_ratio"] is not None),
            default=None,
        ),
        "motions_within_limits_pct": _pct(
            [p["motion_peak_ratio"] <= 1.0 + 1e-9 for p in per if p["planned"]]
        ),
        "time_ms_median": float(np.median(ms)),
        "time_ms_p95": float(np.percentile(ms, 95)),
        "time_ms_max": float(ms.max()),
        "failures": [p["failure"] for p in per if not p["planned"]],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--raw", type=int, default=100, help="raw draws for the valid-goal share")
    ap.add_argument("--checkpoint", default="models/consistency-jerk.ckpt")
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--out", default="reports/novel_scenes")
    args = ap.parse_args()
    hatraj = [sys.executable, "-m", "hatraj.cli"]
    with tempfile.TemporaryDirectory() as tmp:
        scenes_f, results = Path(tmp) / "scenes.jsonl", Path(tmp) / "results.jsonl"
        gen = [*hatraj, "scenes", "--n", str(args.n), "--seed", str(args.seed)]
        drawn = subprocess.run(
            [*gen, "--params", args.params, "--out", str(scenes_f)],
            check=True,
            capture_output=True,
            text=True,
        ).stdout.strip()
        print(drawn)
        raw_f = Path(tmp) / "raw.jsonl"
        raw_gen = [*hatraj, "scenes", "--n", str(args.raw), "--seed", str(args.seed), "--raw"]
        subprocess.run([*raw_gen, "--params", args.params, "--out", str(raw_f)], check=True)
        plan = [*hatraj, "plan", str(scenes_f), "--checkpoint", args.checkpoint]
        runs = {}
        for name, extra in VARIANTS.items():
            proc = subprocess.run([*plan, *extra, "--params", args.params, "--out", str(results)])
            lines = results.read_text().splitlines()
            runs[name] = (proc.returncode, [json.loads(ln) for ln in lines if ln.strip()])
        scenes = {s.scene_id: s for s in load_scenes(scenes_f)}
        raw_scenes = load_scenes(raw_f)
    params = check_params(load_params(args.params))
    collision = make_collision_model(params.robot, params.collision)
    seed_ompl(params.evaluate.seed)
    line = params_baseline("ik_line", collision, params)
    rrt = params_baseline("rrtconnect", collision, params)

    def strict(s, cands) -> bool:
        return bool(len(cands)) and bool(collision.trajectories_verdict(cands, s.capsules)[0] < 0)

    from hatraj.robot.ik import solve_ik

    raw_goal = [
        solve_ik(
            collision,
            s.goal_position,
            s.goal_rotation,
            params.ik,
            np.random.default_rng(k),
            s.capsules,
        ).success
        for k, s in enumerate(raw_scenes)
    ]
    base = {}
    for s in scenes.values():
        base[s.scene_id] = {"line_ok": strict(s, line(s)), "rrtconnect_ok": strict(s, rrt(s))}
    summaries, per_scene = {}, {}
    for name, (code, rows) in runs.items():
        per = [_judge(collision, scenes[r["scene_id"]], r, base[r["scene_id"]]) for r in rows]
        summaries[name] = _summary(per, code)
        per_scene[name] = per
    hard = [k for k, b in base.items() if not b["line_ok"]]
    summary = {
        "checkpoint": args.checkpoint,
        "seed": args.seed,
        "scenes": len(scenes),
        "draws": drawn,
        "raw_draws": len(raw_scenes),
        "raw_valid_goal_pct": _pct(raw_goal),
        "hard_scenes": len(hard),
        "rrtconnect_success_strict": _pct([b["rrtconnect_ok"] for b in base.values()]),
        "rrtconnect_success_strict_hard": _pct([base[k]["rrtconnect_ok"] for k in hard]),
        "line_success_strict": _pct([b["line_ok"] for b in base.values()]),
        "runs": summaries,
        "machine": f"{machine_specs()}, CPU",
    }
    out = Path(args.out)
    write_json_atomic({**summary, "per_scene": per_scene}, out.with_suffix(".json"))
    cmd = f"python benchmarks/novel_scenes.py --n {args.n} --seed {args.seed} " + (
        f"--raw {args.raw} --checkpoint {args.checkpoint}"
    )
    s = summary
    table = ""
    for name, r in s["runs"].items():
        table += (
            f"| {name} | {s['scenes']} | {_f(r['no_goal_pct'])} | {_f(r['success_strict'])} | "
            f"{_f(r['success_strict_hard'])} | {r['returned']}, "
            f"{r['returned_rejected_by_meshes']} | {_f(r['fallback_pct'])} | "
            f"{r['time_ms_median']:.0f} | {r['time_ms_p95']:.0f} | {r['time_ms_max']:.0f} |\n"
        )
    fails = ""
    for name, r in s["runs"].items():
        fails += f"\nFailures of `{name}`:\n\n" + (
            "".join(f"- {w}\n" for w in r["failures"]) or "- none\n"
        )
    limits = "; ".join(
        f"{name}: {_f(r['motions_within_limits_pct'])} % (largest peak / limit "
        f"{r['motion_peak_ratio_max']})"
        for name, r in s["runs"].items()
    )
    write_text_atomic(
        "# The planner on new scenes (`hatraj scenes` + `hatraj plan`)\n\n"
        f"{s['scenes']} scenes drawn with seed {args.seed} (not the dataset's): {s['draws']}. "
        f"Checkpoint `{args.checkpoint}`, machine {s['machine']}. Of {s['raw_draws']} raw "
        f"draws (`--raw`, any goal), {_f(s['raw_valid_goal_pct'])} % have a goal with a valid "
        "IK solution.\n\n"
        "`hatraj plan` is the default call (the anytime search within `planner.deadline_ms`, "
        "with its RRTConnect fallback); `--fallback none` is the learned planner alone. "
        "Every returned trajectory and its executed positions are judged again by the strict "
        "verdict on the meshes. *Hard*: the "
        f"{s['hard_scenes']} scenes whose straight joint line start -> IK goal fails that "
        "check. Times: each call's own `timing_ms.total`.\n\n"
        "| call | scenes | no goal % | strict % | strict % (hard) | returned, rejected by the "
        "meshes | fallback % | median ms | p95 ms | max ms |\n"
        "|---|---|---|---|---|---|---|---|---|---|\n"
        f"{table}"
        f"| RRTConnect + shortcut (evaluate's baseline) | {s['scenes']} | | "
        f"{_f(s['rrtconnect_success_strict'])} | {_f(s['rrtconnect_success_strict_hard'])} "
        "| | | | | |\n"
        f"| straight line | {s['scenes']} | | {_f(s['line_success_strict'])} | 0 | | | | | |\n\n"
        f"Returned motions within the velocity, acceleration and jerk limits: {limits}.\n"
        f"{fails}\nRerun: `{cmd}`\n",
        out.with_suffix(".md"),
    )
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
