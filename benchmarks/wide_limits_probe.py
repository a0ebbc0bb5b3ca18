"""Probe: RRTConnect out of given starts with the joint limits of
``ur5_joint_limited_robot.urdf`` (+-pi on every joint) and with those of ``robot.urdf``
(``ur5_robot.urdf``: +-2 pi, the elbow +-pi), the same scenes, goals and checks.

Since 2026-12-22 the limits are the URDF's in every stage; this script's report of that day
was made before, with +-2 pi on every joint set inside it. Each start plans to its IK
goal set (the best ``1 + planner.goal_alternatives`` solutions; with the wide limits also each
solution with one joint shifted by +-2 pi where that stays inside them), reversed as the
fallback plans, ``--seeds`` OMPL seeds, ``--budget`` s each::

    python benchmarks/wide_limits_probe.py --family nominal --seed 221238 --n 100 \\
        --ids 00024,00048,00049,00084
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from harness import family_scenes, machine_specs, md_table, params_with, write_report
from hatraj.data.ompl_planning import plan_path, seed_ompl
from hatraj.robot.factory import make_collision_model
from hatraj.robot.ik import solve_ik
from hatraj.robot.kinematics import joint_turns


def _shifted(goals: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``goals [S, 6]`` and each with one joint turned by +-2 pi where it stays in limits
    (the fallback's ``planner.goal_turns``)."""
    return np.concatenate([goals, *(joint_turns(g, lo, hi) for g in goals)])


def _times(col, scene, goals, seeds: int, budget: float, goal_bias: float) -> list:
    q0 = np.asarray(scene.q_start, float)
    out = []
    for k in range(seeds):
        seed_ompl(k, strict=False)
        t = time.perf_counter()
        res = plan_path(col, scene.capsules, goals, q0, "rrtconnect", 10**7, 0.0, goal_bias,
                        True, False, True, time_limit_s=budget)  # fmt: skip
        out.append(round(time.perf_counter() - t, 3) if res.path is not None else None)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--family", required=True)
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--n", type=int, default=100, help="the family's draw (as the report's)")
    ap.add_argument("--ids", required=True, help="scene indices, comma-separated (00024,...)")
    ap.add_argument("--seeds", type=int, default=4, help="OMPL seeds per start")
    ap.add_argument("--budget", type=float, default=3.0, help="s per RRTConnect run")
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--out", default="reports/wide_limits_probe")
    args = ap.parse_args()
    p = params_with(args.params)
    limited = dataclasses.replace(p.robot, urdf="ur5_joint_limited_robot.urdf")
    narrow = make_collision_model(limited, p.collision)
    wide = make_collision_model(p.robot, p.collision)
    ids = set(args.ids.split(","))
    scenes = [s for s in family_scenes(narrow, p, args.family, args.n, args.seed)
              if s.scene_id.rsplit("-", 1)[1] in ids]  # fmt: skip
    rows, record = [], {"scenes": {}}
    m = 1 + p.planner.goal_alternatives
    for s in scenes:
        q0 = np.asarray(s.q_start, float)
        rng = np.random.default_rng(0)
        g = solve_ik(narrow, s.goal_position, s.goal_rotation, p.ik, rng, s.capsules)
        goals = g.solutions[:m]
        bias = p.generate.goal_bias
        wide_goals = _shifted(goals, wide.lower, wide.upper)
        rec = {
            "q_start": q0.tolist(),
            "pi": _times(narrow, s, goals, args.seeds, args.budget, bias),
            "2pi": _times(wide, s, wide_goals, args.seeds, args.budget, bias),
        }
        record["scenes"][s.scene_id] = rec
        gap = float(np.min(np.pi - np.abs(q0)))

        def cell(ts: list) -> str:
            ok = [t for t in ts if t is not None]
            return f"{len(ok)} / {len(ts)}" + (f", median {np.median(ok):.3f} s" if ok else "")

        rows.append([s.scene_id, f"{gap:.3f}", cell(rec["pi"]), cell(rec["2pi"])])
        print(rows[-1], flush=True)
    cmd = (
        f"python benchmarks/wide_limits_probe.py --family {args.family} --seed {args.seed} "
        f"--n {args.n} --ids {args.ids} --seeds {args.seeds} --budget {args.budget}"
    )
    record["command"] = cmd
    lines = [
        "# RRTConnect out of given starts with the joint limits at +-pi and at +-2 pi",
        "",
        f"`{cmd}` on {machine_specs()}. Planned (of the OMPL seeds) within {args.budget} s, "
        "reversed to the IK goal set (+-2 pi: with each goal's one-joint 2 pi shifts); the "
        "wider limits exist only in this probe.",
        "",
        *md_table(["scene", "start to a limit (rad)", "+-pi", "+-2 pi"], rows),
    ]
    write_report(args.out, lines, record)


if __name__ == "__main__":
    main()
