"""The trained planner on scenes it has never seen, through the user's command line.

Draws ``--n`` scenes with ``hatraj scenes`` (the dataset's distribution, a seed other than
``generate.seed``), plans them with ``hatraj plan`` **without** fallback, and writes the
success rates and times to ``reports/novel_scenes.md`` / ``.json``. Usage::

    python benchmarks/novel_scenes.py --n 20 --seed 1 --checkpoint models/consistency-jerk.ckpt
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from hatraj.core.io import write_json_atomic, write_text_atomic


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--checkpoint", default="models/consistency-jerk.ckpt")
    ap.add_argument("--out", default="reports/novel_scenes")
    args = ap.parse_args()
    hatraj = [sys.executable, "-m", "hatraj.cli"]
    with tempfile.TemporaryDirectory() as tmp:
        scenes, results = Path(tmp) / "scenes.jsonl", Path(tmp) / "results.jsonl"
        gen = [*hatraj, "scenes", "--n", str(args.n), "--seed", str(args.seed)]
        subprocess.run([*gen, "--out", str(scenes)], check=True)
        plan = [*hatraj, "plan", str(scenes), "--checkpoint", args.checkpoint]
        proc = subprocess.run([*plan, "--out", str(results)])
        rows = [json.loads(line) for line in results.read_text().splitlines() if line.strip()]
    # a scene whose goal has no valid IK solution cannot be planned by any method (the
    # dataset drops such scenes: `ik_not_converged`, `ik_no_valid_solution`)
    solvable = [r for r in rows if "IK found no valid goal" not in r.get("warnings", [])]
    ms = np.array([r["inference_ms"] for r in solvable], float)
    summary = {
        "checkpoint": args.checkpoint,
        "scenes": len(rows),
        "seed": args.seed,
        "exit_code": proc.returncode,
        "success_paper": 100.0 * float(np.mean([r["success"] for r in rows])),
        "success_strict": 100.0 * float(np.mean([r["success_strict"] for r in rows])),
        "solvable_scenes": len(solvable),
        "success_paper_solvable": 100.0 * float(np.mean([r["success"] for r in solvable])),
        "success_strict_solvable": 100.0 * float(np.mean([r["success_strict"] for r in solvable])),
        "fallback_used": int(sum(bool(r["fallback_used"]) for r in rows)),
        "time_ms_median": float(np.median(ms)),
        "time_ms_p95": float(np.percentile(ms, 95)),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, CPU",
    }
    out = Path(args.out)
    write_json_atomic(summary, out.with_suffix(".json"))
    cmd = f"python benchmarks/novel_scenes.py --n {args.n} --seed {args.seed} " + (
        f"--checkpoint {args.checkpoint}"
    )
    write_text_atomic(
        "# The planner on new scenes (`hatraj scenes` + `hatraj plan`, no fallback)\n\n"
        f"{summary['scenes']} scenes drawn with seed {args.seed} (not the dataset's), "
        f"checkpoint `{args.checkpoint}`, machine {summary['machine']}.\n\n"
        "A scene counts as solvable when the planner's IK finds a valid goal configuration "
        "(the dataset drops the others before planning; no planner can solve them). Times over "
        "solvable scenes.\n\n"
        "| scenes | solvable | paper success % (all / solvable) | strict success % (all / "
        "solvable) | fallback used | median ms | p95 ms |\n"
        "|---|---|---|---|---|---|---|\n"
        f"| {summary['scenes']} | {summary['solvable_scenes']} | "
        f"{summary['success_paper']:.0f} / {summary['success_paper_solvable']:.0f} | "
        f"{summary['success_strict']:.0f} / {summary['success_strict_solvable']:.0f} | "
        f"{summary['fallback_used']} | {summary['time_ms_median']:.0f} | "
        f"{summary['time_ms_p95']:.0f} |\n\n"
        f"Rerun: `{cmd}`\n",
        out.with_suffix(".md"),
    )
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
