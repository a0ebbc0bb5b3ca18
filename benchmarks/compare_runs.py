"""Side by side: several ``benchmarks/shifted_scenes.py`` runs on the same scenes.

Each run's JSON (its command, machine and per-family summaries) becomes one row per family:
learned alone, RRTConnect alone and default strict success (hard subset), the fallback's
share, the learned first batch's pass rate and success@1 / @8, and the call times; then one
row per run over every scene of every family (pooled from its per-scene rows). ``--name``
gives each run its arm's name and ``--rerun`` its rerun command (default: the JSON's own).
Usage::

    python benchmarks/compare_runs.py reports/prior_ablation/*.json --out reports/prior_ablation.md
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from hatraj.core.io import write_text_atomic

_CALLS = {"learned alone": "learned_alone", "RRTConnect alone": "rrtconnect_alone"}


def _call(f: dict, name: str) -> dict:
    """One call's family summary, as ``{strict, strict_hard, fallback, ms_median, ms_p95}``
    (the JSON of ``shifted_scenes.py`` since 2026-12-18, or the ``calls`` one before)."""
    if "calls" in f:
        return f["calls"][name]
    v = f[_CALLS.get(name, name)]
    return {
        "strict": v["success_strict"],
        "strict_hard": v["success_strict_hard"],
        "fallback": v["fallback"],
        "ms_median": v["time_ms_median"],
        "ms_p95": v["time_ms_p95"],
    }


def pooled(run: dict) -> dict[str, dict[str, float]]:
    """Per call over every scene of the run: strict success %, fallback %, median / p95 ms."""
    rows = [r for rs in run.get("per_scene", {}).values() for r in rs]
    out = {}
    for name in ("learned alone", "RRTConnect alone", "default"):
        got = [r[name] for r in rows if name in r]
        if not got:
            continue
        ms = np.array([g["ms"] for g in got])
        out[name] = {
            "scenes": len(got),
            "strict": round(100 * float(np.mean([g["valid"] for g in got])), 1),
            "fallback": round(100 * float(np.mean([g["fallback"] for g in got])), 1),
            "ms_median": round(float(np.median(ms)), 1),
            "ms_p95": round(float(np.percentile(ms, 95)), 1),
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("runs", nargs="+", help="shifted_scenes JSON files")
    ap.add_argument("--out", required=True)
    ap.add_argument("--title", default="Levers of the learned prior on the shifted families")
    ap.add_argument("--name", action="append", default=[], help="each run's name, in order")
    ap.add_argument("--rerun", action="append", default=[], help="each run's rerun command")
    args = ap.parse_args()
    runs = [(Path(f).stem, json.loads(Path(f).read_text())) for f in args.runs]
    if args.name:
        if len(args.name) != len(runs):
            ap.error(f"--name: {len(args.name)} given for {len(runs)} runs (one per run)")
        runs = [(n, r) for n, (_, r) in zip(args.name, runs)]
    if args.rerun and len(args.rerun) != len(runs):
        ap.error(f"--rerun: {len(args.rerun)} given for {len(runs)} runs (one per run)")
    families = list(dict.fromkeys(fam for _, r in runs for fam in r["families"]))
    lines = [f"# {args.title}\n", "Each run (its rerun command) on the same scenes:\n"]
    for i, (name, r) in enumerate(runs):
        cmd = args.rerun[i] if args.rerun else r["command"]
        lines.append(f"- `{name}`: `{cmd}` ({r['machine']})")
    lines += [
        "",
        "| family | run | scenes | hard | line % | learned alone % (hard) | default % (hard) "
        "| fallback % | pass % | @1 % | @8 % | learned ms med / p95 | default ms med / p95 "
        "| RRTConnect % (hard), ms med / p95 |",
        "|---|---|" + "---:|" * 12,
    ]
    for fam in families:
        for name, r in runs:
            f = r["families"].get(fam)
            if f is None:
                continue
            la, df = _call(f, "learned alone"), _call(f, "default")
            rc = _call(f, "RRTConnect alone")
            lines.append(
                f"| {fam} | {name} | {f['scenes']} | {f['hard']} | {f['line']} | "
                f"{la['strict']} ({la['strict_hard']}) | {df['strict']} ({df['strict_hard']}) "
                f"| {df['fallback']} | {f['pass_rate']} | {f['success_at_1']} | "
                f"{f['success_at_n']} | {la['ms_median']} / {la['ms_p95']} | "
                f"{df['ms_median']} / {df['ms_p95']} | {rc['strict']} ({rc['strict_hard']}), "
                f"{rc['ms_median']} / {rc['ms_p95']} |"
            )
    pools = [(name, pooled(r)) for name, r in runs]
    if any(p for _, p in pools):
        lines += [
            "",
            "Every family pooled (per-scene rows):",
            "",
            "| run | scenes | learned alone % | ms med / p95 | RRTConnect alone % | ms med / p95 "
            "| default % | fallback % | ms med / p95 |",
            "|---|" + "---:|" * 8,
        ]
        for name, p in pools:
            if not p:
                continue
            la, rc, df = p["learned alone"], p["RRTConnect alone"], p["default"]
            lines.append(
                f"| {name} | {df['scenes']} | {la['strict']} | {la['ms_median']} / {la['ms_p95']} "
                f"| {rc['strict']} | {rc['ms_median']} / {rc['ms_p95']} | {df['strict']} "
                f"| {df['fallback']} | {df['ms_median']} / {df['ms_p95']} |"
            )
    write_text_atomic("\n".join(lines) + "\n", args.out)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
