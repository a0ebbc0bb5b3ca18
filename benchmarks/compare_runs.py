"""Side by side: several ``benchmarks/shifted_scenes.py`` runs on the same scenes.

Each run's JSON (its command, machine and per-family summaries) becomes one row per family:
learned alone and default strict success (hard subset), the learned first batch's pass
rate and success@1 / @8, and the learned and default call times. Usage::

    python benchmarks/compare_runs.py reports/prior_ablation/*.json --out reports/prior_ablation.md
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from hatraj.core.io import write_text_atomic


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("runs", nargs="+", help="shifted_scenes JSON files")
    ap.add_argument("--out", required=True)
    ap.add_argument("--title", default="Levers of the learned prior on the shifted families")
    args = ap.parse_args()
    runs = [(Path(f).stem, json.loads(Path(f).read_text())) for f in args.runs]
    families = list(dict.fromkeys(fam for _, r in runs for fam in r["families"]))
    lines = [f"# {args.title}\n", "Each run (its rerun command below) on the same scenes:\n"]
    for name, r in runs:
        lines.append(f"- `{name}`: `{r['command']}` ({r['machine']})")
    lines += [
        "",
        "| family | run | scenes | hard | line % | learned alone % (hard) | default % (hard) "
        "| fallback % | pass % | @1 % | @8 % | learned ms med / p95 | default ms med / p95 "
        "| RRTConnect % (hard), ms med |",
        "|---|---|" + "---:|" * 12,
    ]
    for fam in families:
        for name, r in runs:
            f = r["families"].get(fam)
            if f is None:
                continue
            la, df = f["calls"]["learned alone"], f["calls"]["default"]
            rc = f["calls"]["RRTConnect alone"]
            lines.append(
                f"| {fam} | {name} | {f['scenes']} | {f['hard']} | {f['line']} | "
                f"{la['strict']} ({la['strict_hard']}) | {df['strict']} ({df['strict_hard']}) "
                f"| {df['fallback']} | {f['pass_rate']} | {f['success_at_1']} | "
                f"{f['success_at_n']} | {la['ms_median']} / {la['ms_p95']} | "
                f"{df['ms_median']} / {df['ms_p95']} | {rc['strict']} ({rc['strict_hard']}), "
                f"{rc['ms_median']} |"
            )
    write_text_atomic("\n".join(lines) + "\n", args.out)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
