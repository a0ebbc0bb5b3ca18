"""Benchmark: the planner's call time and success, with and without its deadline.

On new scenes (drawn like ``hatraj scenes --seed SEED``: the dataset's distribution and
filter, a seed the dataset never used) and on the test split, each scene planned by the
user's :class:`hatraj.planner.Planner` (default checkpoint and params, after its load-time
warm-up), timed around the call (wall clock, this process only):

- the default call (anytime search, ``planner.deadline_ms``), its stages' medians;
- the same call at other deadlines (success vs deadline), without one, and without the
  RRTConnect fallback (the learned planner alone);
- the paper's exhaustive call (``anytime=False``: all ``evaluate.n_candidates`` sampled and
  refined where needed, no fallback), as ``evaluate`` measures it;
- RRTConnect + shortcut to the same IK goal with the same sine-mode smoothing, checks and
  time law (``sampler="rrtconnect"``), side by side: time to an executable motion and its
  executed jerk;
- throughput of ``plan_batch`` (scenes per second), and the network alone: eager vs
  ``torch.compile`` (``--compile``), threads, bfloat16 where the CPU has it.

Every returned trajectory is judged again: the strict verdict on the meshes, and its motion
within the velocity / acceleration / jerk limits. Writes ``reports/latency.json`` / ``.md``.
Usage::

    python benchmarks/bench_latency.py --n 100 --seed 6262 --compile
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np
import torch

from harness import machine_specs
from hatraj.core.config import check_params, load_params
from hatraj.core.io import write_json_atomic, write_text_atomic
from hatraj.data.generate import draw_scenes
from hatraj.data.metrics import joint_jerk_ms
from hatraj.evaluation.evaluate import load_test_scenes
from hatraj.learning.condition import Condition
from hatraj.planner.planner import Planner
from hatraj.sampling import sample

DEADLINES = (25.0, 50.0, 100.0, 300.0)


def _stats(ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms, float)
    return {
        "median_ms": float(np.median(a)),
        "p95_ms": float(np.percentile(a, 95)),
        "max_ms": float(a.max()),
        "mean_ms": float(a.mean()),
    }


def _row(planner: Planner, scenes, label: str, **kw) -> dict:
    """Plan every scene with ``kw``; wall time, strict success, judged outputs."""
    col = planner.collision
    wall, ok, fb, dur, jerk, stages = [], [], [], [], [], []
    judged_bad = over = 0
    for s in scenes:
        t = time.perf_counter()
        r = planner.plan(s, **kw)
        wall.append(1e3 * (time.perf_counter() - t))
        ok.append(r.trajectory is not None)
        fb.append(bool(r.fallback_used))
        stages.append(r.timing_ms)
        if r.trajectory is not None:
            judged_bad += int(col.trajectories_verdict(r.trajectory[None], s.capsules)[0] >= 0)
            m = r.motion
            if m is not None:
                over += int(max(m.peak_ratios().values()) > 1.0 + 1e-6)
                dur.append(m.duration)
                if len(m.positions) >= 4:
                    jerk.append(float(joint_jerk_ms(m.positions[None], 1.0 / m.rate_hz)[0]))
    keys = sorted({k for t in stages for k in t})
    return {
        "row": label,
        "options": {k: v for k, v in kw.items()},
        "scenes": len(scenes),
        "strict_success_pct": 100.0 * float(np.mean(ok)),
        "fallback_pct": 100.0 * float(np.mean(fb)),
        **_stats(wall),
        "returned_rejected_by_meshes": judged_bad,
        "motions_over_limits": over,
        "exec_duration_s_median": float(np.median(dur)) if dur else None,
        "exec_joint_jerk_median": float(np.median(jerk)) if jerk else None,
        "stage_median_ms": {k: float(np.median([t.get(k, 0.0) for t in stages])) for k in keys},
        "stage_p95_ms": {
            k: float(np.percentile([t.get(k, 0.0) for t in stages], 95)) for k in keys
        },
    }


def _network(planner: Planner, scene, compile_: bool) -> dict:
    """One consistency step on ``n`` candidates: eager (1 / 2 threads), bf16 autocast if the
    CPU has bf16 instructions, ``torch.compile`` (first-call compile time too)."""
    g = planner.solve_goal(scene, 0)
    cond = Condition.from_scenes([scene], g[None])
    cm = planner.consistency

    def run(n: int, precision: str = "32-true", reps: int = 15) -> float:
        ts = []
        for _ in range(reps):
            t = time.perf_counter()
            with torch.inference_mode():
                sample(
                    cm,
                    cond,
                    n,
                    guidance=planner.cm_guidance,
                    generator=torch.Generator().manual_seed(0),
                    precision=precision,
                )
            ts.append(1e3 * (time.perf_counter() - t))
        return float(np.median(ts[2:]))

    out: dict = {"eager": {}}
    threads0 = torch.get_num_threads()
    for th in sorted({1, threads0}):
        torch.set_num_threads(th)
        out["eager"][f"threads_{th}"] = {str(n): run(n) for n in (16, 150)}
    torch.set_num_threads(threads0)
    flags = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").exists() else ""
    if "avx512_bf16" in flags or "amx_bf16" in flags:
        out["bf16"] = {str(n): run(n, "bf16-mixed") for n in (16, 150)}
    else:
        out["bf16"] = "not measured: this CPU has no AVX512-BF16 / AMX"
    if compile_:
        eager = cm.student
        cm.student = torch.compile(eager, dynamic=False)
        try:
            first = {}
            for n in (16, 150):
                t = time.perf_counter()
                run(n, reps=1)
                first[str(n)] = time.perf_counter() - t
            out["compiled"] = {str(n): run(n) for n in (16, 150)}
            out["compile_first_call_s"] = first
        finally:
            cm.student = eager
    return out


def _throughput(planner: Planner, scenes, batch: int) -> dict:
    """Scenes per second: one default call per scene, and ``plan_batch`` of ``batch``
    scenes per call (one sampler call per round for all of them) with a deadline of
    ``batch`` times ``planner.deadline_ms``."""
    t = time.perf_counter()
    ok_seq = sum(planner.plan(s).trajectory is not None for s in scenes)
    seq = time.perf_counter() - t
    t = time.perf_counter()
    ok = 0
    for i in range(0, len(scenes), batch):
        part = scenes[i : i + batch]
        res = planner.plan_batch(part, deadline_ms=len(part) * planner.planner_cfg.deadline_ms)
        ok += sum(r.trajectory is not None for r in res)
    wall = time.perf_counter() - t
    return {
        "batch": batch,
        "scenes": len(scenes),
        "sequential_scenes_per_s": len(scenes) / seq,
        "sequential_strict_success_pct": 100.0 * ok_seq / len(scenes),
        "scenes_per_s": len(scenes) / wall,
        "strict_success_pct": 100.0 * ok / len(scenes),
    }


def _md(report: dict) -> str:
    lines = [
        "# Planner call time and success (`benchmarks/bench_latency.py`)",
        "",
        f"Machine: {report['machine']}. Checkpoint `{report['checkpoint']}`, default params "
        f"(`planner.deadline_ms` {report['deadline_ms']:.0f}, first batch "
        f"{report['first_candidates']}, then {', '.join(report['order'])}). Wall time of each "
        "`Planner.plan` call after the load-time warm-up. *Rejected*: returned trajectories "
        "the strict mesh verdict rejects; *over*: returned motions above a velocity, "
        "acceleration or jerk limit.",
        "",
    ]
    for name, rows in report["sets"].items():
        lines += [
            f"## {name}",
            "",
            "| call | strict % | fallback % | median ms | p95 ms | max ms | rejected | over "
            "| executed s (median) | executed jerk rad²/s⁶ (median) |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in rows:
            jerk = r["exec_joint_jerk_median"]
            dur = r["exec_duration_s_median"]
            lines.append(
                f"| {r['row']} | {r['strict_success_pct']:.0f} | {r['fallback_pct']:.0f} "
                f"| {r['median_ms']:.0f} | {r['p95_ms']:.0f} | {r['max_ms']:.0f} "
                f"| {r['returned_rejected_by_meshes']} | {r['motions_over_limits']} "
                f"| {'' if dur is None else f'{dur:.2f}'} "
                f"| {'' if jerk is None else f'{jerk:.3g}'} |"
            )
        d = rows[0]
        med = ", ".join(f"{k} {v:.1f}" for k, v in d["stage_median_ms"].items() if v > 0.05)
        p95 = ", ".join(f"{k} {v:.0f}" for k, v in d["stage_p95_ms"].items() if v > 0.5)
        lines += ["", f"Default call, stage medians (ms): {med}. Stage p95 (ms): {p95}.", ""]
    t = report["throughput"]
    lines += [
        "## Throughput and the network",
        "",
        f"{t['scenes']} new scenes, one default call each: **"
        f"{t['sequential_scenes_per_s']:.1f} scenes/s** "
        f"({t['sequential_strict_success_pct']:.0f} % strict); `plan_batch` of {t['batch']} "
        f"per call (deadline {t['batch']} x `planner.deadline_ms`): "
        f"**{t['scenes_per_s']:.1f} scenes/s** ({t['strict_success_pct']:.0f} % strict).",
        "",
        "One consistency step of the network (ms, median; 16 / 150 candidates): "
        + "; ".join(
            f"eager {k.replace('_', ' ')}: {v['16']:.1f} / {v['150']:.1f}"
            for k, v in report["network"]["eager"].items()
        )
        + ".",
    ]
    net = report["network"]
    if "compiled" in net:
        c, f = net["compiled"], net["compile_first_call_s"]
        lines.append(
            f"`torch.compile` (inductor): {c['16']:.1f} / {c['150']:.1f} ms after a first call "
            f"of {f['16']:.0f} s / {f['150']:.0f} s (compilation, per batch shape)."
        )
    bf = net["bf16"]
    lines.append(
        f"bf16: {bf}"
        if isinstance(bf, str)
        else f"bf16 autocast: {bf['16']:.1f} / {bf['150']:.1f} ms"
    )
    lines += ["", "GPU: not measured on a GPU.", "", f"Rerun: `{report['command']}`", ""]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=100, help="new scenes")
    ap.add_argument("--seed", type=int, default=6262)
    ap.add_argument("--test-scenes", type=int, default=50)
    ap.add_argument("--checkpoint", default="models/consistency-jerk.ckpt")
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--compile", action="store_true", help="also time torch.compile")
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument(
        "--compare-first",
        type=int,
        default=16,
        help="also the default call with this first batch (0 = skip)",
    )
    ap.add_argument("--out", default="reports/latency")
    args = ap.parse_args()
    params = check_params(load_params(args.params))
    planner = Planner.load(args.checkpoint, device="cpu", params=params)
    other = None
    if args.compare_first > 0 and args.compare_first != params.planner.first_candidates:
        alt = dataclasses.replace(
            params,
            planner=dataclasses.replace(params.planner, first_candidates=args.compare_first),
        )
        other = Planner.load(args.checkpoint, device="cpu", params=alt)
    new = draw_scenes(
        planner.collision, params.scene, args.n, args.seed, ik_cfg=params.ik, discarded={}
    )
    sets = {f"New scenes (seed {args.seed}, n = {len(new)})": new}
    test_path = Path("data/splits/test.parquet")
    if test_path.exists() and args.test_scenes != 0:
        test = load_test_scenes(test_path, args.test_scenes)
        sets[f"Test split (n = {len(test)})"] = test
    out_sets = {}
    for name, scenes in sets.items():
        rows = [_row(planner, scenes, f"default (deadline {params.planner.deadline_ms:.0f} ms)")]
        for d in DEADLINES:
            rows.append(_row(planner, scenes, f"deadline {d:.0f} ms", deadline_ms=d))
        if other is not None:
            rows.append(_row(other, scenes, f"first batch {args.compare_first} (default else)"))
        rows.append(_row(planner, scenes, "no deadline", deadline_ms=0.0))
        rows.append(_row(planner, scenes, "learned only (no fallback)", fallback="none"))
        rows.append(
            _row(planner, scenes, "exhaustive, the paper's call (evaluate)", anytime=False)
        )
        rows.append(_row(planner, scenes, "RRTConnect + smoothing + time law",
                         sampler="rrtconnect"))  # fmt: skip
        out_sets[name] = rows
        for r in rows:
            print(
                f"{name} | {r['row']}: strict {r['strict_success_pct']:.0f} %, median "
                f"{r['median_ms']:.0f} ms, p95 {r['p95_ms']:.0f}, max {r['max_ms']:.0f}",
                flush=True,
            )
    report = {
        "machine": f"{machine_specs()}, CPU torch "
        f"{torch.__version__}, {torch.get_num_threads()} threads",
        "checkpoint": args.checkpoint,
        "deadline_ms": params.planner.deadline_ms,
        "first_candidates": params.planner.first_candidates,
        "order": list(params.planner.order),
        "planner": dataclasses.asdict(params.planner),
        "sets": out_sets,
        "throughput": _throughput(planner, new, args.batch),
        "network": _network(planner, new[0], args.compile),
        "command": "python benchmarks/bench_latency.py "
        f"--n {args.n} --seed {args.seed} --test-scenes {args.test_scenes}"
        + (" --compile" if args.compile else ""),
    }
    out = Path(args.out)
    write_json_atomic(report, out.with_suffix(".json"))
    write_text_atomic(_md(report), out.with_suffix(".md"))
    print(_md(report))


if __name__ == "__main__":
    main()
