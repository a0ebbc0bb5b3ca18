"""The paper's jerk claim, paired: the jerk-regularized vs the plain model on the same scenes,
under several inference settings (each row one params change, as ``ablation.py``).

For every row, both checkpoints plan the first ``--scenes`` test scenes through the user's
``Planner`` (``evaluate.run_learned``, seed ``evaluate.seed``). Reported per model: strict
success, the per-scene median joint / EE jerk of the selected trajectory, the median over
scenes of each scene's median candidate joint jerk (the prior's own smoothness, before the
checks and the selection), and the paired share of scenes where the jerk model is the
smoother one (selected trajectory; candidate median). Writes ``reports/jerk_claim.md`` /
``.json``::

    python benchmarks/jerk_claim.py --scenes 20 --row "default=" \\
        --row "no smoothing=smoothing.modes=0"

Run it alone: timings share the cores.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hatraj.core.io import write_json_atomic, write_text_atomic
from hatraj.evaluation.evaluate import run_learned, smoother_share
from hatraj.planner.planner import Planner

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ablation import add_row_arguments, planned_rows
from harness import machine_specs

STANDARD_ROWS = (
    "default=",
    "no smoothing=smoothing.modes=0",
    "no guidance=consistency_guidance.scale=0",
    "no smoothing, no guidance=smoothing.modes=0,consistency_guidance.scale=0",
)


def _med(rows: list[dict[str, Any]], key: str) -> float | None:
    v = [r[key] for r in rows if r.get(key) == r.get(key) and r.get(key) is not None]
    return float(np.median(v)) if v else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--jerk", default="models/consistency-jerk.ckpt")
    ap.add_argument("--nojerk", default="models/consistency-nojerk.ckpt")
    add_row_arguments(ap, "reports/jerk_claim")
    args = ap.parse_args()
    base, scenes, planned = planned_rows(args, STANDARD_ROWS)
    results = []
    for text, name, ckpt, over, params in planned:
        if ckpt is not None:
            raise SystemExit(f"--row {text!r}: the checkpoints are --jerk and --nojerk")
        rows: list[dict[str, Any]] = []
        for variant, path in (("jerk", args.jerk), ("nojerk", args.nojerk)):
            planner = Planner.load(path, device="cpu", params=params)
            rows += run_learned(
                variant, planner, args.sampler, scenes, warmup=1, steps=over.get("steps")
            )
        out: dict[str, Any] = {"row": name, "overrides": over}
        for v in ("jerk", "nojerk"):
            rv = [r for r in rows if r["method"] == v]
            out[v] = {
                "success_strict": 100.0 * float(np.mean([r["success_strict"] for r in rv])),
                "joint_jerk_median": _med(rv, "joint_jerk_strict"),
                "ee_jerk_median": _med(rv, "ee_jerk_strict"),
                "candidate_joint_jerk_median": _med(rv, "candidate_joint_jerk_median"),
                "valid_joint_jerk_median": _med(rv, "valid_joint_jerk_median"),
                "time_ms_median": _med(rv, "time_ms"),
            }
        for key in (
            "joint_jerk_strict",
            "ee_jerk_strict",
            "candidate_joint_jerk_median",
            "valid_joint_jerk_median",
        ):
            out[f"smoother_pct_{key}"] = smoother_share(rows, "jerk", "nojerk", key)
        results.append(out)
        print(name, out, flush=True)
    machine = f"{machine_specs()}, torch {torch.__version__}, CPU"
    cmd = " ".join(shlex.quote(a) for a in ["python", *sys.argv])
    f = "{:.3g}".format
    lines = [
        "# Jerk claim, paired: jerk-regularized vs plain model",
        "",
        f"`{args.jerk}` vs `{args.nojerk}`, sampler `{args.sampler}`, the first {len(scenes)}"
        f" test scenes of `{args.test}`, seed `evaluate.seed` = {base['evaluate']['seed']},"
        f" {base['evaluate']['n_candidates']} candidates; machine: {machine}. Jerk columns:"
        " medians over scenes (rad²/s⁶, m²/s⁶); candidates = each scene's median over all"
        " its candidates; valid = each scene's median over its strictly valid candidates (what"
        " the paper's max-manipulability rule returns when all end at the inpainted goal);"
        " smoother % = paired share of scenes where the jerk model is lower.",
        "",
        "Rerun: `" + cmd + "`",
        "",
        "| row | params overrides | strict % (jerk / nojerk) | selected joint jerk | "
        "selected EE jerk | candidate joint jerk | smoother % selected joint | "
        "smoother % selected EE | smoother % candidates | valid joint jerk | "
        "smoother % valid |",
        "|---|---|---|---|---|---|---:|---:|---:|---|---:|",
    ]
    for r in results:
        over = ", ".join(f"`{k}={v}`" for k, v in r["overrides"].items()) or "(params.yaml)"
        j, n = r["jerk"], r["nojerk"]

        def pair(key: str, j=j, n=n) -> str:
            a, b = j[key], n[key]
            return f"{'–' if a is None else f(a)} / {'–' if b is None else f(b)}"

        def pct(key: str, r=r) -> str:
            v = r[f"smoother_pct_{key}"]
            return "–" if v is None else f"{v:.0f}"

        lines.append(
            f"| {r['row']} | {over} | {j['success_strict']:.0f} / {n['success_strict']:.0f} | "
            f"{pair('joint_jerk_median')} | {pair('ee_jerk_median')} | "
            f"{pair('candidate_joint_jerk_median')} | {pct('joint_jerk_strict')} | "
            f"{pct('ee_jerk_strict')} | {pct('candidate_joint_jerk_median')} | "
            f"{pair('valid_joint_jerk_median')} | {pct('valid_joint_jerk_median')} |"
        )
    out_p = Path(args.out)
    out_p.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic("\n".join(lines) + "\n", out_p.with_suffix(".md"))
    write_json_atomic(
        {"command": cmd, "machine": machine, "rows": results}, out_p.with_suffix(".json")
    )
    print(f"wrote {out_p.with_suffix('.md')}")


if __name__ == "__main__":
    main()
