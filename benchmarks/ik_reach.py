"""Does the goal IK find a valid solution where one exists? FK goals of random valid
configurations with a drawn human present (so a valid solution exists by construction),
solved by :func:`hatraj.robot.ik.solve_ik` under several ``ik.*`` settings on the same
goals and seeds: the share found, the reasons of the misses, and the time per goal.
Writes ``reports/ik_reach.{md,json}``.

    python benchmarks/ik_reach.py --n 600 --seed 11 --set attempts=32,retry_attempts=0 \\
        --set attempts=32,retry_attempts=96
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from harness import machine_specs
from hatraj.core.config import IKConfig, check_params, load_params
from hatraj.core.io import write_json_atomic, write_text_atomic
from hatraj.data.scene import sample_human
from hatraj.robot.factory import make_collision_model
from hatraj.robot.ik import solve_ik
from hatraj.robot.kinematics import forward_kinematics


def fk_goals(collision, scene_cfg, n: int, seed: int) -> list[tuple[np.ndarray, ...]]:
    """``n`` (goal position, goal rotation, obstacles, the configuration): a human drawn
    like the dataset's, a uniformly drawn configuration valid with that human present."""
    out = []
    i = 0
    while len(out) < n:
        rng = np.random.default_rng(np.random.SeedSequence([seed, i]))
        i += 1
        obs = sample_human(scene_cfg, rng)["capsules"]
        for _ in range(200):
            q = rng.uniform(collision.lower, collision.upper)
            if collision.is_valid(q, obs):
                fk = forward_kinematics(collision.chain, q)
                out.append((fk.ee_pos, fk.ee_rot, obs, q))
                break
    return out


def run(collision, goals, cfg: IKConfig, seed: int) -> dict:
    found, reasons, times = 0, {}, []
    for k, (pos, rot, obs, _) in enumerate(goals):
        rng = np.random.default_rng(np.random.SeedSequence([seed, k]))
        t = time.perf_counter()
        res = solve_ik(collision, pos, rot, cfg, rng, obs)
        times.append(1e3 * (time.perf_counter() - t))
        found += res.success
        if not res.success:
            reasons[res.reason] = reasons.get(res.reason, 0) + 1
    t = np.asarray(times)
    return {
        "found_pct": 100.0 * found / len(goals),
        "missed": len(goals) - found,
        "miss_reasons": reasons,
        "ms_median": float(np.median(t)),
        "ms_p95": float(np.percentile(t, 95)),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--n", type=int, default=600)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--set", action="append", default=[], help="ik keys, e.g. attempts=64")
    ap.add_argument("--out", default="reports/ik_reach")
    args = ap.parse_args()
    p = check_params(load_params(args.params))
    collision = make_collision_model(p.robot, p.collision)
    goals = fk_goals(collision, p.scene, args.n, args.seed)
    solve_ik(collision, *goals[0][:2], p.ik, np.random.default_rng(0), goals[0][2])  # compile
    rows = []
    for spec in args.set or [""]:
        over = dict(kv.split("=") for kv in spec.split(",") if kv)
        cfg = dataclasses.replace(p.ik, **{k: type(getattr(p.ik, k))(v) for k, v in over.items()})
        row = {"set": spec or "params.yaml", **run(collision, goals, cfg, args.seed)}
        rows.append(row)
        print(row, flush=True)
    machine = f"{machine_specs()}"
    write_json_atomic(
        {"n_goals": len(goals), "machine": machine, "rows": rows}, f"{args.out}.json"
    )
    lines = [
        "# Goal IK on FK goals of valid configurations (a human present)",
        "",
        f"{len(goals)} goals, `python benchmarks/ik_reach.py --n {args.n} --seed {args.seed}`"
        f" ({machine}).",
        "",
        "| ik setting | found % | missed | miss reasons | ms median | ms p95 |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| `{r['set']}` | {r['found_pct']:.1f} | {r['missed']} | {r['miss_reasons']} | "
            f"{r['ms_median']:.1f} | {r['ms_p95']:.1f} |"
        )
    write_text_atomic("\n".join(lines) + "\n", f"{args.out}.md")


if __name__ == "__main__":
    main()
