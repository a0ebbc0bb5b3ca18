"""Learning curve of the paper's own formulation: does it plan at the paper's scale?

The paper-faithful setting (:func:`hatraj.core.config.paper_formulation`: pose condition
only, absolute trajectories, no goal inpainting, no refinement or smoothing, the paper's
jerk term and its guided 4-step consistency sampling) trained on N trajectories drawn from
one larger generated pool, for each N of ``--sizes``; the teacher's and the student's
optimiser steps scale with N (``--steps-per-1000``, ``--distill-steps-per-1000``). Each row
is evaluated by the user's ``Planner`` (the paper's exhaustive call) on the same first
``--scenes`` test scenes: paper and strict success, and the raw final position /
orientation error of every candidate (median, 10th percentile).

The pool: ``--pool``, parts ``part-000``, ``part-001``, ... of ``--pool-part-scenes`` scenes
(``--pool-scenes`` in all), each made when missing by the ``generate`` stage's function with
``generate.seed + 1 + k`` (scenes disjoint from the pipeline's and from each other; each part
resumable by shard), so raising ``--pool-scenes`` adds parts and keeps the ones made. A row
draws its subset from the smallest first parts that hold it (``pool_rows_drawn``);
``--pool-only`` makes the pool and stops. Rows are resumable too: training resumes from
its last epoch checkpoint, a row whose student checkpoint exists is evaluated only, and its
evaluation (``evaluation.json`` in the row's folder, for the same scenes, candidates and
student) is reused unless ``--reevaluate``.
Writes ``reports/paper_faithful_curve.json`` (``rows``: ``n_train``, ``success_paper``,
``success_strict``, ``raw_pos_err_median_m``, ``raw_pos_err_p10_m``,
``raw_rot_err_median_deg``, ``raw_rot_err_p10_deg``, ``train_steps``, ``distill_steps``,
``train_wall_s`` (teacher + student, kept in the row's folder for resumed rows) and
``train_resumed`` (then the time since the last restart), ``pool_rows_drawn``,
``eval_wall_s``, ``command``), ``.md`` and a plot, with an extrapolation to 42,000
trajectories (paper success: a least-squares line in log N; the raw errors: a power law in
N; each with its spread from leaving one row out), marked as such. One MLflow run per row.
Run it alone (it trains on both cores)::

    python benchmarks/paper_faithful_curve.py --pool-scenes 17600 \\
        --sizes 1000,2000,4000,8000 --scenes 50
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import yaml

from harness import machine_specs
from hatraj.core.config import check_params, load_params, paper_formulation
from hatraj.core.io import write_json_atomic, write_text_atomic
from hatraj.data.generate import run_generate
from hatraj.data.scene import SceneError
from hatraj.evaluation.evaluate import load_test_scenes
from hatraj.learning.distill import distill_consistency
from hatraj.learning.train import train_diffusion
from hatraj.planner.planner import Planner
from hatraj.tracking.runs import log_metrics, stage_run

PAPER_TRAIN = 42_000  # the paper's training trajectories


def pool_parts(n_scenes: int, part_scenes: int) -> list[int]:
    """Scenes of each part of a pool of ``n_scenes``: parts of ``part_scenes`` (the last
    one smaller), so a pool grows by adding parts and never regenerates the ones it has."""
    if n_scenes < 1 or part_scenes < 1:
        raise SystemExit("--pool-scenes and --pool-part-scenes must be >= 1")
    full, rest = divmod(n_scenes, part_scenes)
    return [part_scenes] * full + ([rest] if rest else [])


def part_dir(pool: Path, k: int) -> Path:
    return pool / f"part-{k:03d}"


def build_pool(
    params: dict[str, Any],
    pool: Path,
    n_scenes: int,
    part_scenes: int,
    as_is: bool = False,
) -> list[int]:
    """Generate the pool's parts (each resumable by shard) unless complete (a part's
    ``generate.json`` is written after its last shard) or ``as_is`` (use the shards there).
    Part ``k`` is the ``generate`` stage's function with ``generate.n_scenes`` = its scenes
    and ``generate.seed + 1 + k`` (scenes disjoint from the pipeline's and from the other
    parts'). Returns the trajectories of each part, in order."""
    counts = []
    sizes = pool_parts(n_scenes, part_scenes)
    for k, n in enumerate(sizes):
        part = part_dir(pool, k)
        marker = part / "generate.json"
        if not marker.exists() and not as_is:
            p = copy.deepcopy(params)
            p["generate"].update(n_scenes=n, seed=p["generate"]["seed"] + 1 + k)
            print(f"generating pool part {k + 1}/{len(sizes)}: {n} scenes -> {part}", flush=True)

            def progress(stats: dict[str, Any], done: int, total: int, k: int = k) -> None:
                print(f"  pool part {k + 1} shard {done}/{total}", flush=True)

            write_json_atomic(run_generate(check_params(p), part, progress), marker)
        shards = sorted(part.glob("shard-*.parquet"))
        counts.append(sum(pq.read_metadata(f).num_rows for f in shards))
    return counts


def write_subset(
    pool: Path, counts: Sequence[int], val: Path, dst: Path, n: int, seed: int
) -> dict[str, int]:
    """``dst/{train,val}.parquet``: ``n`` rows of the smallest first parts of the pool that
    hold ``n`` (a seeded permutation; nested: the first ``n`` of the same permutation for
    every size drawn from the same parts) and the validation split. Returns what it drew
    from (``pool_parts``, ``pool_rows``), also written to ``dst/subset.json``."""
    total, k = 0, 0
    while k < len(counts) and total < n:
        total += counts[k]
        k += 1
    if n > total:
        raise SystemExit(f"--sizes {n}: the pool {pool} has only {total} trajectories")
    files = [f for i in range(k) for f in sorted(part_dir(pool, i).glob("shard-*.parquet"))]
    table = pa.concat_tables([pq.read_table(f) for f in files])
    order = np.random.default_rng(seed).permutation(table.num_rows)[:n]
    dst.mkdir(parents=True, exist_ok=True)
    pq.write_table(table.take(pa.array(order)), dst / "train.parquet")
    pq.write_table(pq.read_table(val), dst / "val.parquet")
    drawn = {"pool_parts": k, "pool_rows": table.num_rows}
    write_json_atomic(drawn, dst / "subset.json")
    return drawn


def evaluate_row(planner: Planner, scenes, n_candidates: int | None) -> dict[str, float]:
    """Paper / strict success and the raw final errors of every candidate."""
    ok_paper, ok_strict, pos, rot = [], [], [], []
    for s in scenes:
        try:
            r = planner.plan(s, n_candidates=n_candidates, full_check=True, anytime=False)
        except SceneError:  # a start in collision: a failure of the scene, not of the model
            ok_paper.append(False)
            ok_strict.append(False)
            continue
        ok_paper.append(r.success)
        ok_strict.append(r.success_strict)
        if r.selection is not None and r.selection.n:
            pos.append(r.selection.pos_err)
            rot.append(np.degrees(r.selection.ang_err))
    p = np.concatenate(pos) if pos else np.full(1, np.nan)
    a = np.concatenate(rot) if rot else np.full(1, np.nan)
    return {
        "success_paper": 100.0 * float(np.mean(ok_paper)),
        "success_strict": 100.0 * float(np.mean(ok_strict)),
        "raw_pos_err_median_m": float(np.median(p)),
        "raw_pos_err_p10_m": float(np.percentile(p, 10)),
        "raw_rot_err_median_deg": float(np.median(a)),
        "raw_rot_err_p10_deg": float(np.percentile(a, 10)),
    }


def evaluation_key(scenes, n_candidates: int | None, student: Path) -> dict[str, Any]:
    """What a row's stored evaluation depends on: the scenes, the candidates, the student."""
    return {
        "scenes": [s.scene_id for s in scenes],
        "candidates": n_candidates,
        "checkpoint_bytes": student.stat().st_size,
    }


def _loo_fit(x: np.ndarray, y: np.ndarray, at: float) -> tuple[float, list[float]]:
    """A least-squares line through ``(x, y)`` evaluated at ``at``, and the values of the
    leave-one-out refits."""

    def fit(xs: np.ndarray, ys: np.ndarray) -> float:
        a, b = np.polyfit(xs, ys, 1)
        return float(a * at + b)

    return fit(x, y), [fit(np.delete(x, i), np.delete(y, i)) for i in range(len(x))]


def _percent(v: float) -> float:
    return float(np.clip(v, 0.0, 100.0))


ERROR_KEYS = ("raw_pos_err_median_m", "raw_pos_err_p10_m", "raw_rot_err_median_deg")


def extrapolate(rows: list[dict[str, Any]], target: int = PAPER_TRAIN) -> dict[str, Any]:
    """At ``target`` trajectories: paper success from a line in log10 N (clipped to
    [0, 100] %), and each raw error of :data:`ERROR_KEYS` from a power law (a line in
    log N, log error), each with the range over leave-one-out refits: extrapolations, not
    measurements."""
    n = np.array([r["n_train"] for r in rows], float)
    if len(rows) < 3 or np.ptp(np.log10(n)) == 0:
        return {"target": target, "note": "fewer than 3 sizes: no extrapolation"}
    x, at = np.log10(n), math.log10(target)
    y = np.array([r["success_paper"] for r in rows], float)
    fit, loo = _loo_fit(x, y, at)
    errors = {}
    for key in ERROR_KEYS:
        e = np.array([r[key] for r in rows], float)
        if not np.all(np.isfinite(e) & (e > 0)):
            continue
        fe, le = _loo_fit(x, np.log10(e), at)
        errors[key] = {
            "value": 10**fe,
            "leave_one_out_range": [10 ** min(le), 10 ** max(le)],
            "exponent": float(np.polyfit(x, np.log10(e), 1)[0]),  # error ~ N^exponent
        }
    return {
        "target": target,
        "success_paper": _percent(fit),
        "leave_one_out_range": [_percent(min(loo)), _percent(max(loo))],
        "errors": errors,
        "note": "success: a line in log10 N; raw errors: a power law in N, "
        "through the measured rows",
    }


def _train_wall(row_dir: Path) -> dict[str, Any]:
    """``train_wall_s`` (teacher + student) and ``train_resumed`` (then the time since the
    last restart); None where not recorded."""
    f = row_dir / "train_wall.json"
    if f.exists():
        return json.loads(f.read_text())
    old = row_dir / "train_wall_s.txt"  # the earlier record: one uninterrupted run
    if old.exists():
        return {"train_wall_s": float(old.read_text()), "train_resumed": False}
    return {"train_wall_s": None, "train_resumed": None}


def _subset(subset_file: Path) -> dict[str, Any]:
    """What the row's training subset was drawn from (``pool_rows_drawn``: trajectories of
    the pool parts it drew from); None where not recorded."""
    if not subset_file.exists():
        return {"pool_rows_drawn": None}
    return {"pool_rows_drawn": json.loads(subset_file.read_text())["pool_rows"]}


def _seconds(v: float | None, resumed: bool | None = False) -> str:
    return "n/a" if v is None else f"{v:.0f}" + (" †" if resumed else "")


def write_report(report: dict[str, Any], out: Path) -> None:
    rows = report["rows"]
    ex = report["extrapolation"]
    lines = [
        "# The paper's formulation vs training trajectories",
        "",
        f"Paper-faithful setting (`hatraj.core.config.paper_formulation`), pool "
        f"`{report['pool']}` ({report['pool_rows']} trajectories in parts of "
        f"{report['pool_part_rows']}), evaluated on the first "
        f"{report['scenes']} test scenes by the `Planner`'s exhaustive call. Machine: "
        f"{report['machine']}. Raw errors: every candidate's final pose. *Drawn from*: the "
        "trajectories of the pool (parts) the row's training subset was drawn from. "
        "† resumed: training time since the last restart only.",
        "",
        "| N train | drawn from | teacher steps | student steps | paper % | strict % | raw pos. "
        "err. median / p10 (m) | raw rot. err. median / p10 (deg) | training s | evaluation s |",
        "|---:|---:|---:|---:|---:|---:|---|---|---:|---:|",
    ]
    for r in rows:
        drawn = r.get("pool_rows_drawn")
        lines.append(
            f"| {r['n_train']} | {'n/a' if drawn is None else drawn} | {r['train_steps']} | "
            f"{r['distill_steps']} | "
            f"{r['success_paper']:.0f} | {r['success_strict']:.0f} | "
            f"{r['raw_pos_err_median_m']:.3f} / {r['raw_pos_err_p10_m']:.3f} | "
            f"{r['raw_rot_err_median_deg']:.1f} / {r['raw_rot_err_p10_deg']:.1f} | "
            f"{_seconds(r['train_wall_s'], r.get('train_resumed'))} | "
            f"{_seconds(r['eval_wall_s'])} |"
        )
    if "success_paper" in ex:
        lines += [
            "",
            f"**Extrapolation (not a measurement)** to {ex['target']:,} trajectories: paper "
            f"success {ex['success_paper']:.0f} % (leave-one-out range "
            f"{ex['leave_one_out_range'][0]:.0f}–{ex['leave_one_out_range'][1]:.0f} %), "
            f"{ex['note']}.",
        ]
        for key, e in ex.get("errors", {}).items():
            lo, hi = e["leave_one_out_range"]
            lines.append(
                f"- `{key}`: {e['value']:.3g} (leave-one-out {lo:.3g}–{hi:.3g}; error ∝ "
                f"N^{e['exponent']:.2f})"
            )
    else:
        lines += ["", f"Extrapolation: {ex['note']}."]
    lines += ["", f"Rerun: `{report['command']}`", ""]
    write_text_atomic("\n".join(lines), out.with_suffix(".md"))
    write_json_atomic(report, out.with_suffix(".json"))
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.ticker import NullFormatter

        fig, (ax, ae) = plt.subplots(1, 2, figsize=(9, 3.4))
        ns = [r["n_train"] for r in rows]
        ax.semilogx(ns, [r["success_paper"] for r in rows], "o-", label="paper criterion")
        ax.semilogx(ns, [r["success_strict"] for r in rows], "s-", label="strict")
        ax.set_ylabel("success (%)")
        ax.set_ylim(-2, 102)
        for key, label in (("raw_pos_err_median_m", "median"), ("raw_pos_err_p10_m", "p10")):
            (line,) = ae.loglog(ns, [r[key] for r in rows], "o-", label=f"{label} (measured)")
            e = ex.get("errors", {}).get(key)
            if e is not None:  # the fitted power law out to the target: an extrapolation
                xs = np.geomspace(ns[0], ex["target"], 32)
                ys = e["value"] * (xs / ex["target"]) ** e["exponent"]
                ae.loglog(xs, ys, "--", color=line.get_color(), label=f"{label} (power law)")
                lo, hi = e["leave_one_out_range"]
                ae.vlines(ex["target"], lo, hi, color=line.get_color(), alpha=0.5)
        ae.axhline(0.05, color="grey", lw=0.8, ls=":", label="5 cm tolerance")
        ae.set_ylabel("raw final position error (m)")
        for a in (ax, ae):
            ticks = ns + ([ex["target"]] if a is ae and "errors" in ex else [])
            a.set_xticks(ticks, [f"{t:,}" for t in ticks], rotation=45)
            a.xaxis.set_minor_formatter(NullFormatter())
            a.set_xlabel("training trajectories")
            a.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out.with_suffix(".png"), dpi=120)
        plt.close(fig)
    except ImportError:  # matplotlib is a dependency; a plot is a convenience
        pass


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--pool", default="build/paper_faithful_curve/pool")
    ap.add_argument("--pool-scenes", type=int, default=17600, help="scenes of all parts")
    ap.add_argument(
        "--pool-part-scenes",
        type=int,
        default=8800,
        help="scenes per pool part (a larger --pool-scenes adds parts, keeps the ones made)",
    )
    ap.add_argument("--pool-only", action="store_true", help="make the pool, then stop")
    ap.add_argument(
        "--pool-as-is",
        action="store_true",
        help="use the pool's shards as they are (an interrupted pool: its size is reported)",
    )
    ap.add_argument("--sizes", default="1000,2000,4000,8000")
    ap.add_argument("--steps-per-1000", type=int, default=1900, help="teacher steps per 1000")
    ap.add_argument("--distill-steps-per-1000", type=int, default=640)
    ap.add_argument("--scenes", type=int, default=50, help="first N test scenes")
    ap.add_argument("--candidates", type=int, default=None, help="default evaluate's")
    ap.add_argument("--splits", default="data/splits")
    ap.add_argument("--work", default="build/paper_faithful_curve")
    ap.add_argument("--out", default="reports/paper_faithful_curve")
    ap.add_argument(
        "--reevaluate",
        action="store_true",
        help="evaluate every row again (default: a row's stored evaluation of the same "
        "scenes, candidates and student is reused)",
    )
    args = ap.parse_args(argv)
    base = load_params(args.params)
    paper = paper_formulation(base)
    pool, work, splits = Path(args.pool), Path(args.work), Path(args.splits)
    counts = build_pool(base, pool, args.pool_scenes, args.pool_part_scenes, args.pool_as_is)
    print(f"pool: {sum(counts)} trajectories in {len(counts)} part(s) {counts}", flush=True)
    if args.pool_only:
        return {"pool": str(pool), "pool_rows": sum(counts), "pool_part_rows": counts}
    scenes = load_test_scenes(splits / "test.parquet", args.scenes)
    given = list(argv) if argv is not None else sys.argv[1:]
    cmd = shlex.join(["python", "benchmarks/paper_faithful_curve.py", *given])
    machine = f"{machine_specs()}, CPU"
    out = Path(args.out)
    rows: list[dict[str, Any]] = []
    for n in (int(v) for v in args.sizes.split(",")):
        steps = max(1, round(args.steps_per_1000 * n / 1000))
        dsteps = max(1, round(args.distill_steps_per_1000 * n / 1000))
        row_dir = work / f"n{n}"
        student = row_dir / "consistency-jerk.ckpt"
        p = copy.deepcopy(paper)
        p["train"].update(max_steps=steps, max_epochs=1_000_000)
        p["distill"].update(max_steps=dsteps, max_epochs=1_000_000)
        wall_file = row_dir / "train_wall.json"  # teacher + student, kept for resumed rows
        subset_file = row_dir / "splits" / "subset.json"
        if not student.exists():
            t0 = time.perf_counter()
            resumed = (row_dir / "train").exists() or (row_dir / "distill").exists()
            if not subset_file.exists():  # a resumed row keeps the subset it trained on
                seed = base["split"]["seed"]
                write_subset(pool, counts, splits / "val.parquet", row_dir / "splits", n, seed)
            (row_dir / "params.yaml").write_text(yaml.safe_dump(p, sort_keys=False))
            print(f"[N={n}] teacher: {steps} steps; student: {dsteps} steps", flush=True)
            train_diffusion(
                check_params(p), "jerk", row_dir / "splits", row_dir / "diffusion-jerk.ckpt",
                row_dir / "train",
            )  # fmt: skip
            distill_consistency(
                check_params(p), "jerk", row_dir / "diffusion-jerk.ckpt", row_dir / "splits",
                student, row_dir / "distill",
            )  # fmt: skip
            # resumed: the time since the last restart, not the whole training
            wall = {"train_wall_s": time.perf_counter() - t0, "train_resumed": resumed}
            write_json_atomic(wall, wall_file)
        eval_file = row_dir / "evaluation.json"  # reused while its key holds
        key = evaluation_key(scenes, args.candidates, student)
        stored = json.loads(eval_file.read_text()) if eval_file.exists() else {}
        if stored.get("key") == key and not args.reevaluate:
            measured = stored["row"]
        else:
            t0 = time.perf_counter()
            planner = Planner.load(student, device="cpu", params=p)
            measured = evaluate_row(planner, scenes, args.candidates)
            measured["eval_wall_s"] = time.perf_counter() - t0
            write_json_atomic({"key": key, "row": measured}, eval_file)
        row = {
            "n_train": n,
            "train_steps": steps,
            "distill_steps": dsteps,
            **measured,
            "checkpoint": str(student),
            **_train_wall(row_dir),
            **_subset(subset_file),
            "command": cmd,
        }
        rows.append(row)
        print(row, flush=True)
        with stage_run(f"paper-faithful curve: N={n}", {"n_train": n, "command": cmd[:500]}):
            log_metrics({k: v for k, v in row.items() if isinstance(v, (int, float))})
        report = {
            "command": cmd,
            "machine": machine,
            "pool": str(pool),
            "pool_rows": sum(counts),
            "pool_part_rows": counts,
            "scenes": len(scenes),
            "rows": rows,
            "extrapolation": extrapolate(rows),
        }
        write_report(report, out)
    return report


if __name__ == "__main__":
    main()
