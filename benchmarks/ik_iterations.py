"""How many DLS iterations the goal IK needs: the iteration at which each attempt converges,
and the goals (and time) for several ``ik.max_iters`` budgets on the same scenes and seeds.

The goal configuration is the max-manipulability valid solution among the attempts that
converge, so a smaller budget changes a goal only where some attempt converges late. Scenes
from a split (Parquet, solvable by construction) or ``draw:SEED`` (drawn like the dataset's
by ``hatraj scenes``' own function, unsolvable ones included). Writes
``reports/ik_iterations.{md,json}``.

    python benchmarks/ik_iterations.py --scenes data/splits/train.parquet --n 300 \\
        --scenes draw:5 --n 400 --budgets 150 50 40
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from harness import machine_specs
from hatraj.core.config import IKConfig, check_params, load_params
from hatraj.core.io import write_json_atomic, write_text_atomic
from hatraj.data.generate import draw_scenes
from hatraj.evaluation.evaluate import load_test_scenes
from hatraj.robot.factory import make_collision_model
from hatraj.robot.ik import dls_iterations, solve_ik
from hatraj.robot.kinematics import forward_kinematics, pose_error
from hatraj.robot.ur5 import DOF


def convergence_iterations(collision, scene, cfg: IKConfig, seed: int) -> np.ndarray:
    """Iteration at which each attempt first meets the tolerances (-1: never), run with
    the attempts' own random starts (``np.random.default_rng(seed)``)."""
    rng = np.random.default_rng(seed)
    xi = rng.uniform(collision.lower, collision.upper, size=(cfg.attempts, DOF))
    out = np.full(cfg.attempts, -1)
    one = dataclasses.replace(cfg, max_iters=1)
    for it in range(cfg.max_iters):
        fk = forward_kinematics(collision.chain, xi)
        e = pose_error(fk.ee_pos, fk.ee_rot, scene.goal_position, scene.goal_rotation)
        done = (np.linalg.norm(e[:, :3], axis=1) < cfg.position_tol) & (
            np.linalg.norm(e[:, 3:], axis=1) < cfg.orientation_tol
        )
        out[(out < 0) & done] = it
        if done.all():
            break
        xi, _ = dls_iterations(collision, scene.goal_position, scene.goal_rotation, xi, one)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenes", action="append", required=True, help="PARQUET or draw:SEED")
    ap.add_argument("--n", action="append", type=int, required=True, help="first N of each")
    ap.add_argument("--budgets", type=int, nargs="+", default=[150, 50, 40])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="reports/ik_iterations")
    args = ap.parse_args()
    if len(args.n) != len(args.scenes):
        raise SystemExit("give one --n per --scenes")
    params = load_params()
    typed = check_params(params)
    collision = make_collision_model(typed.robot, typed.collision)
    base = typed.ik
    longest = dataclasses.replace(base, max_iters=max(args.budgets))
    sets = []
    for path, n in zip(args.scenes, args.n):
        if path.endswith(".parquet"):
            scenes = load_test_scenes(path, n)
        else:
            scenes = draw_scenes(collision, typed.scene, n, int(path.removeprefix("draw:")))
        its = np.concatenate(
            [convergence_iterations(collision, s, longest, args.seed) for s in scenes]
        )
        conv = its[its >= 0]
        rows = []
        ref = None
        solve_ik(  # untimed warm-up
            collision,
            scenes[0].goal_position,
            scenes[0].goal_rotation,
            base,
            np.random.default_rng(0),
        )
        for b in args.budgets:
            cfg = dataclasses.replace(base, max_iters=b)
            t0 = time.perf_counter()
            goals = [
                solve_ik(
                    collision,
                    s.goal_position,
                    s.goal_rotation,
                    cfg,
                    np.random.default_rng(args.seed),
                    s.capsules,
                ).q
                for s in scenes
            ]
            ms = 1e3 * (time.perf_counter() - t0) / len(scenes)
            ref = goals if ref is None else ref
            same = sum(
                (a is None and b_ is None)
                or (a is not None and b_ is not None and np.array_equal(a, b_))
                for a, b_ in zip(goals, ref)
            )
            solved = sum(g is not None for g in goals)
            rows.append({"max_iters": b, "ms_per_scene": ms, "identical": same, "solved": solved})
            print(path, rows[-1], flush=True)
        sets.append(
            {
                "scenes": path,
                "n": len(scenes),
                "attempts": len(its),
                "converged": len(conv),
                "iteration_p50_p90_p99_max": [
                    float(v) for v in np.percentile(conv, [50, 90, 99, 100])
                ],
                "budgets": rows,
            }
        )
    machine = f"{machine_specs()}"
    cmd = (
        "python benchmarks/ik_iterations.py "
        + " ".join(f"--scenes {p} --n {n}" for p, n in zip(args.scenes, args.n))
        + " --budgets "
        + " ".join(map(str, args.budgets))
    )
    lines = [
        "# Goal IK: iterations needed and the budget `ik.max_iters`",
        "",
        f"{base.attempts} attempts per scene (seed {args.seed}), damping {base.damping}, "
        f"tolerances {base.position_tol} m / {base.orientation_tol} rad; machine {machine}. "
        f"'identical' = the goal configuration equals the one with {args.budgets[0]} iterations "
        "bit for bit (or both fail).",
        "",
        f"Rerun: `{cmd}`",
        "",
        "| scenes | n | attempts converged | convergence iteration p50 / p90 / p99 / max | "
        "max_iters | ms per scene | identical goals | solved |",
        "|---|---:|---:|---|---:|---:|---:|---:|",
    ]
    for s in sets:
        pct = " / ".join(f"{v:.0f}" for v in s["iteration_p50_p90_p99_max"])
        for r in s["budgets"]:
            lines.append(
                f"| `{s['scenes']}` | {s['n']} | {s['converged']} of {s['attempts']} | {pct} | "
                f"{r['max_iters']} | {r['ms_per_scene']:.1f} | {r['identical']} | {r['solved']} |"
            )
    write_text_atomic("\n".join(lines) + "\n", f"{args.out}.md")
    write_json_atomic({"command": cmd, "machine": machine, "sets": sets}, f"{args.out}.json")
    print(f"wrote {args.out}.md")


if __name__ == "__main__":
    main()
