"""The closed loop on human motions our generator never draws, every way side by side.

Families (``hatraj scenes --moving --motion FAMILY``, :mod:`hatraj.data.motion_families`):
curved reaches, a reach redirected mid-way, one that ends off and corrects, a swaying
held-out hand, a person stepping toward the robot, a hand withdrawn before the robot
arrives, two reaches in a row, and ``straight`` (our own generator, the reference). Ways:
``monitored`` (limits-only motions under the online ISO/TS 15066 monitor, ``hatraj follow
--monitor``), ``worst-case`` (timed with the worst-case separation bound, no monitor) and
``no-bound`` (limits only, no monitor: no safe cell, the speed
reference); the human seen as it is or through the simulated body tracker (``--trackers``).

Judged on the meshes against the true human at the same instant: success (at rest within
5 cm / 10 deg of the goal by the end of the budget with no contact; ``withdraw``: at rest
with no contact, the goal having left with the hand), contacts while the robot moves and at
rest (the person moving into it), the longest contact (the time to restore separation),
the longest wait (at rest away from the goal after the human's motion ended, while the
goal's IK is valid), the arrival after the motion ends, replan p50 / p95. Run::

    python benchmarks/human_motions.py --n 50 --seed 515151 --workers 2
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import time

import numpy as np
import torch

from harness import add_run_args, machine_specs, md_table, params_with, write_report
from hatraj.data.motion_families import MOTION_FAMILIES, draw_motion_scene
from hatraj.evaluation.follow import follow_scene
from hatraj.planner.planner import Planner
from hatraj.robot.kinematics import forward_kinematics, rotation_angle

_MOVING = 1e-3  # rad/s: a joint speed above this counts as moving
_STATE: dict = {}


def _init(checkpoint: str, params_path: str, sets: list[str]) -> None:
    torch.set_num_threads(1)
    params = params_with(params_path, sets)
    _STATE["params"] = params
    _STATE["bound"] = Planner.load(checkpoint, device="cpu", params=params)
    free = params_with(params_path, [*sets, "execution.separation=false"])
    _STATE["free"] = Planner.load(checkpoint, device="cpu", params=free)


def _episodes(flags: np.ndarray) -> list[int]:
    """Lengths (samples) of the runs of True in ``flags``."""
    out, n = [], 0
    for f in flags:
        if f:
            n += 1
        elif n:
            out.append(n)
            n = 0
    return out + ([n] if n else [])


def _judge(planner: Planner, scene, run: dict, family: str) -> dict:
    """Per-sample contacts (moving / at rest), the longest contact and wait, the arrival."""
    col = planner.collision
    ex = run["executed"]
    t = np.asarray(ex["time_from_start"])
    q = np.asarray(ex["positions"])
    v = np.abs(np.asarray(ex["velocities"])).max(1)
    rate = planner.exec_cfg.rate_hz
    contact = np.zeros(len(q), bool)
    for i in range(len(q)):
        caps = scene.at(float(t[i])).capsules
        low = col.fast.distances(q[i : i + 1], caps, 10.0)[0].min()
        if low <= 0.0:  # the capsules bound the meshes from below: decide on the meshes
            contact[i] = col.exact.check(q[i : i + 1], caps, clearance=0.0).reason[0] > 0
    moving = v > _MOVING
    fk = forward_kinematics(col.chain, q)
    goals = [scene.at(float(x)) for x in t]
    pos_err = np.linalg.norm(fk.ee_pos - np.stack([g.goal_position for g in goals]), axis=1)
    rot_err = np.degrees(
        [float(rotation_angle(r, g.goal_rotation)) for r, g in zip(fk.ee_rot, goals)]
    )
    at_goal = (pos_err <= planner.eval_cfg.position_tol) & (
        rot_err <= planner.eval_cfg.orientation_tol_deg
    )
    after = t >= scene.end_time
    waits = _episodes(after & ~moving & ~at_goal)
    # a wait that lasts to the end of the run counts only up to the budget's end
    idx = np.nonzero(moving)[0]
    last = idx[-1] + 1 if len(idx) else 0
    ok = run["success"]
    if family == "withdraw":  # the goal left with the hand: at rest, untouched
        ok = bool(run["at_rest"]) and run["contacts"] == 0
    reps = [r["ms"] for r in run["replans"]]
    return {
        "scene_id": run["scene_id"],
        "success": bool(ok),
        "contacts": int(run["contacts"]),
        "contact_samples_moving": int((contact & moving).sum()),
        "contact_samples_at_rest": int((contact & ~moving).sum()),
        "longest_contact_s": max(_episodes(contact), default=0) / rate,
        "longest_wait_s": max(waits, default=0) / rate,
        "arrival_after_motion_s": last / rate - scene.end_time,
        "min_separation_m": float(run["min_separation_m"]),
        "replan_ms": reps,
        "actions": sorted({r["action"] for r in run["replans"]}),
        "warnings": run["warnings"][:3],
    }


def _draw(job: tuple):
    """Scene ``i`` of ``family`` as :func:`~hatraj.data.motion_families.draw_motion_scenes`
    draws it (the same seed sequence and name)."""
    family, seed, i = job
    params, col = _STATE["params"], _STATE["bound"].collision
    rng = np.random.default_rng(np.random.SeedSequence([seed, i]))
    prefix = "moving" if family == "straight" else family
    scene, why = draw_motion_scene(
        col,
        params.scene,
        params.moving,
        params.motions,
        family,
        rng,
        f"{prefix}-{seed}-{i:05d}",
        params.ik,
    )
    if scene is None:
        raise ValueError(f"{family} scene {i} of seed {seed}: not generated ({why})")
    return family, scene


def _task(job: tuple) -> dict:
    family, way, tracker, scene = job
    params = _STATE["params"]
    planner = _STATE["free"] if way == "no-bound" else _STATE["bound"]
    monitor = params.monitor if way == "monitored" else None
    observe = params.observation if tracker == "on" else None
    t0 = time.perf_counter()
    run = follow_scene(planner, scene, "replan", observe=observe, monitor=monitor)
    row = _judge(planner, scene, run, family)
    return {"family": family, "way": way, "tracker": tracker, "wall_s": time.perf_counter() - t0,
            **row}  # fmt: skip


def _summary(rs: list[dict]) -> dict:
    ms = [x for r in rs for x in r["replan_ms"]]
    ok = [r for r in rs if r["success"]]
    arr = [r["arrival_after_motion_s"] for r in ok]
    return {
        "scenes": len(rs),
        "success": 100.0 * len(ok) / max(len(rs), 1),
        "contact_scenes_moving": int(sum(r["contact_samples_moving"] > 0 for r in rs)),
        "contact_scenes_at_rest": int(sum(r["contact_samples_at_rest"] > 0 for r in rs)),
        "longest_contact_s": float(max((r["longest_contact_s"] for r in rs), default=0.0)),
        "longest_wait_s": float(max((r["longest_wait_s"] for r in rs), default=0.0)),
        "waits_over_1s": int(sum(r["longest_wait_s"] > 1.0 for r in rs)),
        "arrival_s_median": float(np.median(arr)) if arr else math.nan,
        "arrival_s_p95": float(np.percentile(arr, 95)) if arr else math.nan,
        "replan_ms_p50": float(np.percentile(ms, 50)) if ms else math.nan,
        "replan_ms_p95": float(np.percentile(ms, 95)) if ms else math.nan,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=50, help="scenes per family")
    ap.add_argument("--seed", type=int, default=515151, help="a seed never used before")
    ap.add_argument("--families", default=",".join(MOTION_FAMILIES))
    ap.add_argument("--ways", default="monitored,worst-case,no-bound")
    ap.add_argument("--trackers", default="off,on", help="the human as it is / tracked")
    ap.add_argument("--workers", type=int, default=1, help="processes (one core each)")
    add_run_args(ap, "reports/human_motions")
    args = ap.parse_args()
    families = args.families.split(",")
    t0 = time.perf_counter()
    ctx = mp.get_context("fork")
    pool = ctx.Pool(args.workers, _init, (args.checkpoint, args.params, args.set))
    scenes: dict[str, list] = {f: [] for f in families}
    draws = [(f, args.seed, i) for f in families for i in range(args.n)]
    for f, s in pool.imap(_draw, draws):  # in order: scene i of each family
        scenes[f].append(s)
    print(f"[human_motions] {len(draws)} scenes drawn in {time.perf_counter() - t0:.0f} s",
          flush=True)  # fmt: skip
    jobs = [
        (f, w, tr, s)
        for f in families
        for w in args.ways.split(",")
        for tr in args.trackers.split(",")
        for s in scenes[f]
    ]
    rows: list[dict] = []
    with pool:
        for k, row in enumerate(pool.imap_unordered(_task, jobs, chunksize=1)):
            rows.append(row)
            if (k + 1) % 10 == 0 or k + 1 == len(jobs):
                el = time.perf_counter() - t0
                eta = el / (k + 1) * (len(jobs) - k - 1)
                print(f"[human_motions] {k + 1}/{len(jobs)} elapsed {el:.0f} s, ETA {eta:.0f} s",
                      flush=True)  # fmt: skip
    summary, table = {}, []
    for f in families:
        for w in args.ways.split(","):
            for tr in args.trackers.split(","):
                rs = [r for r in rows if (r["family"], r["way"], r["tracker"]) == (f, w, tr)]
                s = _summary(rs)
                summary[f"{f} / {w} / tracker {tr}"] = s
                table.append([
                    f, w, tr, s["scenes"], f"{s['success']:.0f}", s["contact_scenes_moving"],
                    s["contact_scenes_at_rest"], f"{s['longest_contact_s']:.2f}",
                    f"{s['longest_wait_s']:.1f} ({s['waits_over_1s']})",
                    f"{s['arrival_s_median']:.2f} / {s['arrival_s_p95']:.2f}",
                    f"{s['replan_ms_p50']:.0f} / {s['replan_ms_p95']:.0f}",
                ])  # fmt: skip
    cmd = f"python benchmarks/human_motions.py --n {args.n} --seed {args.seed}"
    cmd += f" --workers {args.workers}"
    for k in ("families", "ways", "trackers"):
        if getattr(args, k) != ap.get_default(k):
            cmd += f" --{k} {getattr(args, k)}"
    cmd += "".join(f" -S {x}" for x in args.set)
    lines = [
        "# The closed loop on human motions beyond our generator\n",
        f"`{cmd}` on {machine_specs()}, torch {torch.__version__}, CPU, {args.workers} "
        f"worker process(es) side by side; checkpoint `{args.checkpoint}`; "
        f"{time.perf_counter() - t0:.0f} s. Success: at rest within 5 cm / 10 deg of the "
        "goal with no contact (withdraw: at rest, no contact). Contact scenes: a contact on "
        "the meshes against the true human while the robot moves / while it is at rest (the "
        "person moving into it). Longest contact: the time to restore separation. Longest "
        "wait: at rest away from the goal after the motion ended (s; scenes over 1 s). "
        "Arrival: the last motion's end after the human's motion ended (successes).\n",
        *md_table(
            ["family", "way", "tracker", "n", "success %", "contact moving", "contact at rest",
             "longest contact s", "longest wait s (>1 s)", "arrival s med / p95",
             "replan ms p50 / p95"],
            table, right=3,
        ),
    ]  # fmt: skip
    write_report(args.out, lines, {"command": cmd, "summary": summary, "rows": rows})
    print("\n".join(lines))


if __name__ == "__main__":
    main()
