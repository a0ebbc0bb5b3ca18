"""How close the failed scenes' starts are to a joint limit, against all scenes drawn alike.

Reads benchmark reports (``shifted_scenes.py``, ``learned_alone.py``, ``paired_setting.py``
JSON), draws (or loads, ``harness.SCENE_CACHE``) the same scenes from the seed and scene
count in each report's command, and reports per planner / checkpoint / arm the share of its
failed scenes whose start has a joint within ``--near`` rad of a limit (the URDF's; with
``--box-deg 180`` the box ``[-pi, pi]``, the limits before 2026-12-22 and the range the
starts are drawn in), beside the share of all the report's scenes::

    python benchmarks/start_limits.py --report reports/shifted_scenes_221232.json \\
        --report reports/levers/extra_obstacles_221237.json
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import numpy as np

from harness import family_scenes, machine_specs, md_table, params_with, write_report
from hatraj.data.families import FAMILIES
from hatraj.robot.factory import make_collision_model


def _failures(rep: dict) -> dict[str, set[str]]:
    """Failed scene ids per planner / checkpoint / arm of one report."""
    out: dict[str, set[str]] = {}
    if "per_scene" in rep:
        for rows in rep["per_scene"].values():
            for r in rows:
                for arm, v in r.items():
                    if isinstance(v, dict) and ("valid" in v or "strict" in v):
                        ok = v.get("valid", v.get("strict"))
                        out.setdefault(arm, set())
                        if not ok:
                            out[arm].add(r["scene_id"])
    else:  # learned_alone.py: families -> checkpoint -> failures
        for by_ckpt in rep["families"].values():
            for ckpt, v in by_ckpt.items():
                out.setdefault(Path(ckpt).parent.name or ckpt, set()).update(v["failures"])
    return out


def _arg(command: str, flag: str, default: str | None = None) -> str | None:
    m = re.search(rf"{flag} (\S+)", command)
    return m.group(1) if m else default


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--report", action="append", required=True, help="a benchmark JSON")
    ap.add_argument("--near", type=float, default=0.2, help="rad from a joint limit")
    ap.add_argument(
        "--box-deg", type=float, default=None, help="limits +-this (deg) instead of the URDF's"
    )
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--out", default="reports/start_limits")
    args = ap.parse_args()
    params = params_with(args.params)
    col = make_collision_model(params.robot, params.collision)
    lower, upper = (
        (col.lower, col.upper) if args.box_deg is None else col.box(np.radians(args.box_deg))
    )
    named = "the URDF's limits" if args.box_deg is None else f"+-{args.box_deg:g} deg"
    rows, record = [], {"near_rad": args.near, "limits": named, "reports": {}}
    for path in args.report:
        rep = json.loads(Path(path).read_text())
        cmd = rep["command"]
        seed, n = int(_arg(cmd, "--seed")), int(_arg(cmd, "--n", "100"))
        fams = _arg(cmd, "--families", ",".join(FAMILIES)).split(",")
        gap = {}
        for fam in fams:
            for s in family_scenes(col, params, fam, n, seed):
                q = np.asarray(s.q_start, float)
                gap[s.scene_id] = float(np.min(np.minimum(q - lower, upper - q)))
        near_all = float(np.mean([g < args.near for g in gap.values()]))
        rec = {"seed": seed, "scenes": len(gap), "near_share_all": near_all, "arms": {}}
        for arm, failed in sorted(_failures(rep).items()):
            g = sorted((gap[i], i) for i in failed if i in gap)
            k = sum(x < args.near for x, _ in g)
            rec["arms"][arm] = {"failures": len(g), "near": k, "gaps": dict((i, x) for x, i in g)}
            share = f"{k} ({100 * k / len(g):.0f} %)" if g else "0"
            rows.append([Path(path).name, arm, len(g), share, f"{100 * near_all:.1f}"])
        record["reports"][path] = rec
        print(f"{path}: {len(gap)} scenes, {100 * near_all:.1f} % near a limit", flush=True)
    lines = [
        "# The failed scenes' starts and the joint limits",
        "",
        f"`python benchmarks/start_limits.py {' '.join('--report ' + r for r in args.report)}"
        f" --near {args.near}"
        + ("" if args.box_deg is None else f" --box-deg {args.box_deg:g}")
        + f"` on {machine_specs()}. A start is *near* a limit when one of its joints is within "
        f"{args.near} rad of {named}.",
        "",
        *md_table(
            [
                "report",
                "planner / arm",
                "failed scenes",
                "of them near a limit",
                "all scenes near a limit %",
            ],
            rows,
            right=2,
        ),
    ]
    record["command"] = lines[2]
    write_report(args.out, lines, record)


if __name__ == "__main__":
    main()
