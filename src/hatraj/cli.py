"""``hatraj`` command line: ``hatraj scenes``, ``plan``, ``follow``, ``show`` and ``export``.

Exit codes of ``hatraj plan``: 0 every scene got a strictly valid motion; 1 some scene got
none (its line has ``"trajectory": null`` and the ``"failure"``; the summary counts them);
2 bad input (each problem on its own line; the other scenes of a JSONL file are still
planned and written). ``hatraj follow``: 0 every scene succeeded closed loop, 1 some did
not, 2 bad input. Other commands: 0 done, 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from hatraj.cli_common import add_params, err, load_planner, resolve_args_params
from hatraj.cli_output import export, show

__all__ = ["main"]


def _plan(args: argparse.Namespace) -> int:
    from hatraj.core.io import write_text_atomic
    from hatraj.data.scene import SceneError, load_scenes

    problems = 0
    try:
        items = load_scenes(args.scenes)
    except (OSError, SceneError) as exc:
        err(str(exc))
        return 2
    planner = load_planner(args)
    if planner is None:
        return 2
    scenes = []
    for it in items:
        if isinstance(it, SceneError):
            err(str(it))
            problems += 1
            continue
        try:
            planner.check_scene(it)
        except SceneError as exc:
            err(str(exc))
            problems += 1
            continue
        scenes.append(it)
    steps = None
    if args.steps is not None:
        steps = [int(s) for s in args.steps.split(",")] if "," in args.steps else int(args.steps)
    lines = []
    failed = 0
    for s in scenes:
        r = planner.plan(
            s,
            n_candidates=args.candidates,
            sampler=args.sampler,
            steps=steps,
            seed=args.seed,
            fallback=args.fallback,
            rate_hz=args.rate,
            deadline_ms=args.deadline_ms,
        )
        lines.append(json.dumps({**r.to_json(), "checkpoint": str(args.checkpoint)}))
        if r.trajectory is None:
            failed += 1
            print(f"hatraj plan: scene '{s.scene_id}' failed: {r.failure}", file=sys.stderr)
    out = Path(args.out)
    write_text_atomic("".join(line + "\n" for line in lines), out)
    print(
        f"hatraj plan: {len(lines) - failed} scene(s) planned, {failed} failed, "
        f"{problems} rejected (bad input) -> {out}"
    )
    return 2 if problems else (1 if failed else 0)


def _follow(args: argparse.Namespace) -> int:
    from hatraj.core.io import write_text_atomic
    from hatraj.data.scene import SceneError, load_scenes
    from hatraj.evaluation.follow import follow_scene, follow_summary

    try:
        items = load_scenes(args.scenes)
    except (OSError, SceneError) as exc:
        err(str(exc))
        return 2
    bad = [it for it in items if isinstance(it, SceneError)]
    for it in bad:
        err(str(it))
    if bad:
        return 2
    planner = load_planner(args)
    if planner is None:
        return 2
    rows = []
    for s in items:
        try:
            planner.check_scene(s)
        except SceneError as exc:
            err(str(exc))
            return 2
        observe = planner.params.observation if args.observe else None
        monitor = planner.params.monitor if args.monitor else None
        row = {
            **follow_scene(planner, s, args.method, observe=observe, monitor=monitor),
            "checkpoint": str(args.checkpoint),
            "observed": bool(args.observe),
            "monitored": bool(args.monitor),
        }
        rows.append(row)
        print(
            f"hatraj follow: {s.scene_id}: {'ok' if row['success'] else 'FAILED'} "
            f"({len(row['replans'])} replans, {row['contacts']} contacts, final "
            f"{100 * row['final_position_error_m']:.1f} cm)",
            file=sys.stderr,
        )
    write_text_atomic("".join(json.dumps(r) + "\n" for r in rows), args.out)
    sm = follow_summary(rows)
    print(
        f"hatraj follow ({args.method}): {sm['success']:.0f} % of {sm['scenes']} scene(s) "
        f"succeeded, {sm['collisions']} with contact, replan median "
        f"{sm['replan_ms_p50']:.0f} ms / p95 {sm['replan_ms_p95']:.0f} ms -> {args.out}"
    )
    return 0 if all(r["success"] for r in rows) else 1


def _scenes(args: argparse.Namespace) -> int:
    from hatraj.core.io import write_text_atomic
    from hatraj.data.generate import draw_scenes
    from hatraj.data.scene import scene_to_dict
    from hatraj.robot.factory import make_collision_model

    if args.n < 1:
        err("--n must be >= 1")
        return 2
    params = resolve_args_params(args)
    if params is None:
        return 2
    collision = make_collision_model(params.robot, params.collision)
    discarded: dict[str, int] = {}
    ik_cfg = None if args.raw else params.ik
    try:
        if args.moving:
            from hatraj.data.motion_families import MOTION_FAMILIES, draw_motion_scenes

            if args.motion not in MOTION_FAMILIES:
                err(f"--motion must be one of {', '.join(MOTION_FAMILIES)} (got {args.motion!r})")
                return 2

            scenes = draw_motion_scenes(
                collision,
                params.scene,
                params.moving,
                params.motions,
                args.motion,
                args.n,
                args.seed,
                ik_cfg,
            )
        elif args.family:
            from hatraj.data.families import draw_family

            scenes = draw_family(
                collision, params, args.family, args.n, args.seed, discarded, not args.raw
            )
        else:
            scenes = draw_scenes(
                collision, params.scene, args.n, args.seed, ik_cfg=ik_cfg, discarded=discarded
            )
    except ValueError as exc:
        err(str(exc))
        return 2
    text = "".join(json.dumps(scene_to_dict(s)) + "\n" for s in scenes)
    write_text_atomic(text, args.out)
    why = ", ".join(f"{k} {v}" for k, v in sorted(discarded.items())) or "none"
    kept = "any goal (--raw)" if args.raw else "a goal with a valid IK solution"
    if args.family:
        kept += f", family {args.family}"
    if args.moving:
        kept = "a reaching human, " + ("any final goal" if args.raw else "a reachable handover")
    print(
        f"hatraj scenes: {len(scenes)} scenes with {kept} (seed {args.seed}); "
        f"{sum(discarded.values())} draws discarded ({why}) -> {args.out}"
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="hatraj", description="human-aware UR5 trajectories")
    sub = ap.add_subparsers(dest="cmd", required=True)
    g = sub.add_parser(
        "scenes",
        help="draw new scenes the way the dataset keeps them: a valid start and a goal with a "
        "valid IK solution (JSONL, for `plan`)",
    )
    g.add_argument("--n", type=int, default=20, help="number of scenes")
    g.add_argument("--seed", type=int, default=1, help="any seed but generate.seed: new scenes")
    g.add_argument(
        "--raw",
        action="store_true",
        help="keep scenes whose goal has no valid IK solution (the raw distribution)",
    )
    g.add_argument(
        "--moving",
        action="store_true",
        help="a human reaching from rest to the handover (minimum-jerk hand path, moving:)",
    )
    g.add_argument(
        "--motion",
        default="straight",
        help="with --moving: the human's motion (straight: our reach generator; curved, "
        "retarget, correct, sway, step, withdraw, twice: hatraj.data.motion_families)",
    )
    g.add_argument(
        "--family",
        choices=["nominal", "wide", "seated", "clutter", "near_start"],
        help="a shifted scene family (families: in params.yaml; docs/evaluation.md)",
    )
    g.add_argument(
        "--checkpoint",
        default=None,
        help="take the params this checkpoint carries (default: hatraj's packaged params)",
    )
    add_params(g, "the base params")
    g.add_argument("--out", required=True, help="scenes JSONL")
    g.set_defaults(func=_scenes)
    f = sub.add_parser(
        "follow",
        help="closed-loop replanning for moving scenes, simulated at the controller rate",
    )
    f.add_argument("scenes", help="scene JSON or JSONL file (moving or static)")
    f.add_argument("--checkpoint", default="models/consistency-jerk.ckpt")
    f.add_argument(
        "--method",
        choices=["replan", "plan_once", "rrtconnect"],
        default="replan",
        help="replan (the product), plan_once (plan at t = 0, run blindly), rrtconnect "
        "(RRTConnect from scratch every cycle)",
    )
    f.add_argument(
        "--observe",
        action="store_true",
        help="the planner sees the human through a simulated body tracker (observation:); "
        "contacts and success are judged against the true human",
    )
    f.add_argument(
        "--monitor",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="a monitored cell (the default): motions timed within the robot's limits only, "
        "played under the online ISO/TS 15066 separation monitor (monitor:) from the tracked "
        "human; --no-monitor: motions timed with the worst-case separation bound "
        "(execution:), no monitor",
    )
    f.add_argument("--device", default="auto")
    add_params(f, "the checkpoint's own")
    f.add_argument("--out", required=True, help="results JSONL, one line per scene")
    f.set_defaults(func=_follow)
    p = sub.add_parser("plan", help="plan trajectories for scenes (JSON or JSONL)")
    p.add_argument("scenes", help="scene JSON file or JSONL file of scenes (see README)")
    p.add_argument("--checkpoint", default="models/consistency-jerk.ckpt")
    p.add_argument(
        "--sampler",
        choices=["consistency", "diffusion", "rrtconnect"],
        default="consistency",
        help="rrtconnect: the classical planner alone (same checks, smoothing, time law)",
    )
    p.add_argument("--candidates", type=int, default=None, help="default: evaluate.n_candidates")
    p.add_argument(
        "--steps",
        default=None,
        help="consistency steps: M, or a comma list of timesteps like 199,132,66,0",
    )
    p.add_argument("--device", default="auto")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument(
        "--fallback",
        choices=["none", "rrtconnect"],
        default=None,
        help="planner when no candidate passes (default planner.fallback)",
    )
    p.add_argument(
        "--deadline-ms",
        type=float,
        default=None,
        help="each scene's call returns within this (+ one bounded step); 0 = none "
        "(default planner.deadline_ms)",
    )
    p.add_argument(
        "--rate",
        type=float,
        default=None,
        help="controller rate (Hz) of the timed motion: 125 CB3, 500 e-Series "
        "(default execution.rate_hz)",
    )
    add_params(p, "the checkpoint's own")
    p.add_argument("--out", required=True, help="results JSONL, one line per scene")
    p.set_defaults(func=_plan)
    s = sub.add_parser(
        "show", help="draw a scene (and a planned trajectory): PNG, or an interactive HTML viewer"
    )
    s.add_argument("scene", help="scene JSON or JSONL file")
    s.add_argument(
        "result", nargs="?", default=None, help="results JSONL of `hatraj plan` or `follow`"
    )
    s.add_argument("--scene-id", default=None, help="which scene of a JSONL file (default: first)")
    s.add_argument(
        "--checkpoint",
        default=None,
        help="take the params this checkpoint carries (default: hatraj's packaged params)",
    )
    add_params(s, "the base params")
    s.add_argument("--out", default=None, help="PNG path (default scene.png unless --html)")
    s.add_argument("--html", default=None, help="interactive 3-D viewer, one offline HTML file")
    s.set_defaults(func=show)
    e = sub.add_parser(
        "export", help="a planned motion as a URScript servoj program or JointTrajectory JSON"
    )
    e.add_argument("results", help="results JSONL of `hatraj plan`")
    e.add_argument("--format", choices=["urscript", "json", "rosbag2"], default="urscript")
    e.add_argument(
        "--scene-id",
        default=None,
        help="which result (default: the first; rosbag2: every planned one)",
    )
    e.add_argument(
        "--trajectory-topic",
        default=None,
        help="rosbag2: the JointTrajectory topic (default: the UR driver's "
        "/scaled_joint_trajectory_controller/joint_trajectory)",
    )
    e.add_argument(
        "--joint-states-topic",
        default=None,
        help="rosbag2: the JointState topic, the motion at the controller rate (default: "
        "/joint_states)",
    )
    e.add_argument(
        "--gap", type=float, default=1.0, help="rosbag2: seconds between two plans' motions"
    )
    e.add_argument(
        "--checkpoint",
        default=None,
        help="take the params this checkpoint carries (default: hatraj's packaged params)",
    )
    add_params(e, "the base params (servoj lookahead and gain)")
    e.add_argument(
        "--out", required=True, help="output file (.script or .json), or a rosbag2 folder"
    )
    e.set_defaults(func=export)
    args = ap.parse_args(argv)
    if getattr(args, "rate", None) is not None and not args.rate > 0:
        err("--rate must be > 0 (Hz)")
        return 2
    if getattr(args, "candidates", None) is not None and args.candidates < 1:
        err("--candidates must be >= 1")
        return 2
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
