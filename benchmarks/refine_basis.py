"""The refinement's variables and smoothness: waypoints vs a sine-mode correction.

For each setting (``--set modes=8,smooth_weight=0.1``; keys of ``refine:``, the rest from
params.yaml) plans the test scenes with both consistency students through ``Planner.plan``
(``full_check``, the evaluate stage's call) and runs the no-network control (IK + joint line
+ the same refinement) on the same scenes. Reported per setting and model: strict success,
strict success before refinement, the scenes that needed refinement, the selected joint jerk
(mean, median; and over the refined scenes alone) and the refinement's time per refined
scene. Writes ``reports/refine_basis.md`` / ``.json``::

    python benchmarks/refine_basis.py --set modes=0 --set modes=8 --set modes=16
"""

from __future__ import annotations

import argparse
import copy
import json
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from harness import machine_specs
from hatraj.core.config import check_params, load_params
from hatraj.core.io import write_json_atomic, write_text_atomic
from hatraj.data.metrics import joint_jerk_ms
from hatraj.evaluation.evaluate import load_test_scenes, params_baseline, run_baseline
from hatraj.planner.planner import Planner


def _parse(setting: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for part in setting.split(","):
        key, _, value = part.partition("=")
        out[key.strip()] = float(value) if "." in value or "e" in value else int(value)
    return out


def _learned(planner: Planner, scenes, dt: float) -> dict[str, Any]:
    ok, ok_raw, refined, jerk, jerk_ref, t_ref = [], [], [], [], [], []
    for s in scenes:
        res = planner.plan(s, full_check=True)
        sel = res.selection
        if sel is None:
            ok.append(False)
            ok_raw.append(False)
            continue
        good = sel.best_strict >= 0
        raw = res.selection_unrefined
        was_refined = raw is not None and raw.best_strict < 0  # no sampled candidate passed
        ok.append(good)
        ok_raw.append(raw.best_strict >= 0 if raw is not None else good)
        if was_refined:
            refined.append(s.scene_id)
            t_ref.append(res.timing_ms["refinement"])
        if good:
            j = float(joint_jerk_ms(res.trajectory[None], dt)[0])
            jerk.append(j)
            if was_refined:
                jerk_ref.append(j)
    return {
        "strict": 100.0 * float(np.mean(ok)),
        "strict_unrefined": 100.0 * float(np.mean(ok_raw)),
        "refined_scenes": len(refined),
        "refined_solved": len(jerk_ref),
        "joint_jerk_mean": float(np.mean(jerk)) if jerk else None,
        "joint_jerk_median": float(np.median(jerk)) if jerk else None,
        "refined_joint_jerk": [round(v, 1) for v in jerk_ref],
        "refinement_ms_median": float(np.median(t_ref)) if t_ref else None,
    }


def _control(params, scenes, dt: float) -> dict[str, Any]:
    from hatraj.data.ompl_planning import seed_ompl
    from hatraj.robot.factory import make_collision_model

    cfg = params.evaluate
    collision = make_collision_model(params.robot, params.collision)
    seed_ompl(cfg.seed)
    plan = params_baseline("ik_line_refined", collision, params)
    t0 = time.perf_counter()
    rows = run_baseline("ik_line_refined", plan, scenes, collision, cfg, dt)
    ms = 1e3 * (time.perf_counter() - t0) / len(scenes)
    jerk = [r["joint_jerk_strict"] for r in rows if r["success_strict"]]
    return {
        "strict": 100.0 * float(np.mean([r["success_strict"] for r in rows])),
        "joint_jerk_mean": float(np.mean(jerk)) if jerk else None,
        "joint_jerk_median": float(np.median(jerk)) if jerk else None,
        "ms_per_scene": ms,
    }


def _fmt(v: float | None) -> str:
    if v is None:
        return "–"
    return f"{v:.3g}" if abs(v) < 1e4 else f"{v:.2e}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--set", action="append", required=True, help="refine overrides, k=v,...")
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--test", default="data/splits/test.parquet")
    ap.add_argument("--models", default="models")
    ap.add_argument("--scenes", type=int, default=-1)
    ap.add_argument("--no-control", action="store_true")
    ap.add_argument("--out", default="reports/refine_basis")
    ap.add_argument("--append", action="store_true", help="add the rows to --out's table")
    args = ap.parse_args()
    raw = load_params(args.params)
    base = check_params(raw)
    dt = base.jerk.dt
    scenes = load_test_scenes(args.test, args.scenes)
    rows: list[dict[str, Any]] = []
    commands: list[str] = []
    prev = Path(args.out + ".json")
    if args.append and prev.is_file():
        old = json.loads(prev.read_text())
        rows, commands = old["rows"], old["commands"]
    for setting in args.set:
        over = _parse(setting)
        p = copy.deepcopy(raw)
        p["refine"].update(over)
        params = check_params(p)
        row: dict[str, Any] = {"setting": setting, "refine": dict(p["refine"])}
        for v in ("jerk", "nojerk"):
            planner = Planner.load(Path(args.models) / f"consistency-{v}.ckpt", "cpu", p)
            row[v] = _learned(planner, scenes, dt)
            print(setting, v, row[v], flush=True)
        if not args.no_control:
            row["control"] = _control(params, scenes, dt)
            print(setting, "control", row["control"], flush=True)
        rows.append(row)
    machine = f"{machine_specs()}, CPU"
    commands.append("python benchmarks/refine_basis.py " + shlex.join(sys.argv[1:]))
    write_json_atomic({"machine": machine, "commands": commands, "rows": rows}, prev)
    lines = [
        "# Refinement variables: waypoints vs sine-mode correction",
        "",
        f"{len(scenes)} test scenes, consistency students of `{args.models}`, machine "
        f"{machine}. Joint jerk in rad²/s⁶ of the strictly selected trajectory. "
        "Rerun (each command adds its rows):",
        "",
        *[f"    {c}" for c in commands],
        "",
        "| refine setting | model | strict % | before refinement % | refined scenes "
        "(solved) | joint jerk mean / median | jerk of the refined selections | "
        "refinement ms (median) |",
        "|---|---|---:|---:|---:|---:|---|---:|",
    ]
    for r in rows:
        for v in ("jerk", "nojerk"):
            m = r[v]
            lines.append(
                f"| `{r['setting']}` | {v} | {m['strict']:.0f} | {m['strict_unrefined']:.0f} | "
                f"{m['refined_scenes']} ({m['refined_solved']}) | "
                f"{_fmt(m['joint_jerk_mean'])} / {_fmt(m['joint_jerk_median'])} | "
                f"{', '.join(_fmt(x) for x in m['refined_joint_jerk']) or '–'} | "
                f"{_fmt(m['refinement_ms_median'])} |"
            )
        if "control" in r:
            c = r["control"]
            lines.append(
                f"| `{r['setting']}` | IK + line + refinement | {c['strict']:.0f} | – | – | "
                f"{_fmt(c['joint_jerk_mean'])} / {_fmt(c['joint_jerk_median'])} | – | "
                f"{_fmt(c['ms_per_scene'])} (per scene, all) |"
            )
    write_text_atomic("\n".join(lines) + "\n", Path(args.out + ".md"))


if __name__ == "__main__":
    main()
