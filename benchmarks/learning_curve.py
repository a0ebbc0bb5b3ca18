"""Learning curve of the default recipe: the learned planner's success and smoothness vs the
number of training trajectories and vs the teacher's optimiser steps.

Each row trains the ``jerk`` teacher (``train:`` with ``max_steps`` fixed, epochs unbounded)
on the first N rows of ``data/splits/train.parquet`` (the split is shuffled, so they are a
random subset; validation rows unchanged), distils it with the ``distill:`` section (its
``max_steps`` fixed too), and evaluates the student through the user's ``Planner`` on the
same test scenes and seed as ``evaluate`` (:func:`hatraj.evaluation.evaluate.run_learned`).
Rows ``N:steps``; the row equal to the pipeline's own recipe can reuse its checkpoint
(``--reuse N:steps=PATH``). Writes ``reports/learning_curve.md`` / ``.json`` after every row
(a rerun skips rows whose student checkpoint exists in ``build/learning_curve``) and logs one
MLflow run per row. Run it alone: it trains on both cores::

    python benchmarks/learning_curve.py --scenes 50 \\
        --row 125:960 --row 250:960 --row 500:960 --row 1000:240 --row 1000:480 \\
        --row 1000:960 --row 1000:1920 --reuse 1000:960=models/consistency-jerk.ckpt
"""

from __future__ import annotations

import argparse
import copy
import json
import shlex
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import torch

from harness import machine_specs
from hatraj.core.config import check_params, load_params
from hatraj.core.io import write_json_atomic, write_text_atomic
from hatraj.evaluation.evaluate import load_test_scenes, run_learned, summarize
from hatraj.learning.distill import distill_consistency
from hatraj.learning.train import train_diffusion
from hatraj.planner.planner import Planner
from hatraj.tracking.runs import log_metrics, stage_run

COLUMNS = (
    ("success_paper", "paper %", "{:.0f}"),
    ("success_strict", "strict %", "{:.0f}"),
    ("success_strict_unrefined", "strict before refine %", "{:.0f}"),
    ("success_strict_at_1", "strict@1 %", "{:.0f}"),
    ("success_strict_at_10", "strict@10 %", "{:.0f}"),
    ("pass_rate_strict", "candidate pass %", "{:.1f}"),
    ("joint_jerk_strict", "joint jerk (rad²/s⁶)", "{:.3g}"),
    ("ee_jerk_strict", "EE jerk (m²/s⁶)", "{:.3g}"),
    ("ee_path_strict", "EE path (m)", "{:.3f}"),
    ("time_ms_median", "median ms", "{:.0f}"),
)


def parse_row(text: str) -> tuple[int, int]:
    """``"N:steps"`` -> (N training trajectories, teacher optimiser steps)."""
    try:
        n, steps = (int(v) for v in text.split(":"))
    except ValueError:
        raise SystemExit(f"--row {text!r}: expected N:steps, e.g. 500:960") from None
    if n < 1 or steps < 1:
        raise SystemExit(f"--row {text!r}: N and steps must be >= 1")
    return n, steps


def subset_splits(src: Path, dst: Path, n: int) -> None:
    """``dst/{train,val}.parquet``: the first ``n`` training rows, all validation rows."""
    dst.mkdir(parents=True, exist_ok=True)
    train = pq.read_table(src / "train.parquet")
    if n > train.num_rows:
        raise SystemExit(f"N={n} exceeds the {train.num_rows} training rows of {src}")
    pq.write_table(train.slice(0, n), dst / "train.parquet")
    shutil.copyfile(src / "val.parquet", dst / "val.parquet")


def row_params(base: dict[str, Any], steps: int, distill_steps: int) -> dict[str, Any]:
    p = copy.deepcopy(base)
    p["train"].update(max_steps=steps, max_epochs=100_000)  # the steps decide
    p["distill"].update(max_steps=distill_steps, max_epochs=100_000)
    return p


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--row", action="append", required=True, help="N:steps (repeatable)")
    ap.add_argument("--reuse", action="append", default=[], help="N:steps=CHECKPOINT")
    ap.add_argument("--distill-steps", type=int, default=640, help="student optimiser steps")
    ap.add_argument("--scenes", type=int, default=50, help="first N test scenes")
    ap.add_argument("--splits", default="data/splits")
    ap.add_argument("--work", default="build/learning_curve")
    ap.add_argument("--out", default="reports/learning_curve")
    args = ap.parse_args()
    base = load_params()
    reuse = {parse_row(r.split("=", 1)[0]): r.split("=", 1)[1] for r in args.reuse}
    scenes = load_test_scenes(Path(args.splits) / "test.parquet", args.scenes)
    machine = f"{machine_specs()}, torch {torch.__version__}, CPU"
    cmd = " ".join(shlex.quote(a) for a in [sys.executable.split("/")[-1], *sys.argv])
    out = Path(args.out)
    done_path = out.with_suffix(".json")
    done = json.loads(done_path.read_text())["rows"] if done_path.exists() else []
    results: list[dict[str, Any]] = []
    for text in args.row:
        n, steps = parse_row(text)
        key = f"{n}:{steps}"
        prev = next((r for r in done if r["row"] == key), None)
        work = Path(args.work) / f"n{n}-s{steps}"
        student = Path(reuse.get((n, steps), work / "consistency-jerk.ckpt"))
        params = row_params(base, steps, args.distill_steps)
        t0 = time.perf_counter()
        train_s = distill_s = None
        if not student.exists():
            subset_splits(Path(args.splits), work / "splits", n)
            print(f"[{key}] training the teacher ({steps} steps on {n} trajectories)", flush=True)
            rep = train_diffusion(
                check_params(params),
                "jerk",
                work / "splits",
                work / "diffusion-jerk.ckpt",
                work / "train",
            )
            train_s = rep["wall_s"]
            print(f"[{key}] distilling ({args.distill_steps} steps)", flush=True)
            rep = distill_consistency(
                check_params(params),
                "jerk",
                work / "diffusion-jerk.ckpt",
                work / "splits",
                student,
                work / "distill",
            )
            distill_s = rep["wall_s"]
        elif prev is not None:
            results.append(prev)
            continue
        planner = Planner.load(student, device="cpu", params=base)
        rows = run_learned(key, planner, "consistency", scenes, warmup=1)
        summary = summarize(rows)
        results.append(
            {
                "row": key,
                "train_trajectories": n,
                "teacher_steps": steps,
                "distill_steps": args.distill_steps,
                "checkpoint": str(student),
                "train_wall_s": train_s,
                "distill_wall_s": distill_s,
                "wall_s": time.perf_counter() - t0,
                "summary": summary,
            }
        )
        print(key, {k: summary.get(k) for k, _, _ in COLUMNS}, flush=True)
        with stage_run(f"learning curve: {key}", {"row": key, "command": cmd[:500]}):
            log_metrics({k: v for k, v in summary.items() if v is not None})
        write_report(results, out, cmd, machine, len(scenes), base)
    write_report(results, out, cmd, machine, len(scenes), base)
    print(f"wrote {out.with_suffix('.md')}")


def write_report(
    results: list[dict[str, Any]],
    out: Path,
    cmd: str,
    machine: str,
    n_scenes: int,
    base: dict[str, Any],
) -> None:
    lines = [
        "# Learning curve of the default recipe",
        "",
        f"`jerk` teacher trained on the first N rows of the training split for the given "
        f"optimiser steps (batch {base['train']['batch_size']}, lr {base['train']['lr']}), "
        f"distilled for {results[0]['distill_steps'] if results else '?'} steps; the student "
        f"evaluated by the `Planner` on the first {n_scenes} test scenes, seed "
        f"{base['evaluate']['seed']}, {base['evaluate']['n_candidates']} candidates, every "
        "other setting from params.yaml. Machine: "
        f"{machine}. Quality columns are means over strictly successful scenes.",
        "",
        "Rerun: `" + cmd + "`",
        "",
        "| N trajectories | teacher steps | checkpoint | "
        + " | ".join(c[1] for c in COLUMNS)
        + " |",
        "|---:|---:|---|" + "---|" * len(COLUMNS),
    ]
    for r in results:
        cells = []
        for key, _, fmt in COLUMNS:
            v = r["summary"].get(key)
            cells.append("–" if v is None else fmt.format(v))
        lines.append(
            f"| {r['train_trajectories']} | {r['teacher_steps']} | `{r['checkpoint']}` | "
            + " | ".join(cells)
            + " |"
        )
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic("\n".join(lines) + "\n", out.with_suffix(".md"))
    write_json_atomic(
        {"command": cmd, "machine": machine, "rows": results}, out.with_suffix(".json")
    )


if __name__ == "__main__":
    main()
