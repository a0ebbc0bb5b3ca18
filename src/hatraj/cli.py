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

__all__ = ["main"]


def _err(msg: str) -> None:
    print(f"hatraj: error: {msg}", file=sys.stderr)


def _load_planner(args: argparse.Namespace):
    """``Planner.load`` of ``--checkpoint`` on ``--device``, its own params with
    ``--params`` and ``-S`` over them, or None after one clear error line (a params value
    names section.key; a bad checkpoint says so)."""
    from hatraj.core.config import ConfigError
    from hatraj.planner.planner import Planner

    try:
        return Planner.load(
            args.checkpoint, device=args.device, params=args.params, overrides=args.set
        )
    except ConfigError as exc:
        _err(str(exc))
    except Exception as exc:  # unknown or unsafe checkpoint: one clear line
        _err(f"cannot load checkpoint {args.checkpoint}: {exc}")
    return None


def _params(args: argparse.Namespace):
    """The params of a command without a planner: ``--checkpoint``'s stored ones when it is
    given, else hatraj's packaged defaults; ``--params`` and ``-S`` over them. None after
    one clear error line."""
    from hatraj.core.config import ConfigError
    from hatraj.core.sources import resolve_params
    from hatraj.learning.ddpm import safe_load_checkpoint, stored_params

    base = None
    try:
        if args.checkpoint is not None:
            if not Path(args.checkpoint).is_file():
                _err(f"{args.checkpoint}: checkpoint not found")
                return None
            base = stored_params(safe_load_checkpoint(args.checkpoint)["hyper_parameters"])
            if base is None and args.params is None:
                _err(
                    f"{args.checkpoint}: this checkpoint carries no params (written before "
                    "checkpoints stored them): pass --params params.yaml"
                )
                return None
        return resolve_params(base, args.params, args.set)
    except (ConfigError, ValueError, OSError) as exc:
        _err(str(exc))
    return None


def _add_params(p: argparse.ArgumentParser, what: str) -> None:
    """``--params`` and ``-S`` of a subcommand (``what``: where the base params come from)."""
    p.add_argument(
        "--params",
        default=None,
        help=f"a params file; the keys it names override {what} (default: none)",
    )
    p.add_argument(
        "-S",
        "--set",
        dest="set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override one params key (a YAML value, as `dvc exp run -S` spells it)",
    )


def _plan(args: argparse.Namespace) -> int:
    from hatraj.core.io import write_text_atomic
    from hatraj.data.scene import SceneError, load_scenes

    problems = 0
    try:
        items = load_scenes(args.scenes)
    except (OSError, SceneError) as exc:
        _err(str(exc))
        return 2
    planner = _load_planner(args)
    if planner is None:
        return 2
    scenes = []
    for it in items:
        if isinstance(it, SceneError):
            _err(str(it))
            problems += 1
            continue
        try:
            planner.check_scene(it)
        except SceneError as exc:
            _err(str(exc))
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
        _err(str(exc))
        return 2
    bad = [it for it in items if isinstance(it, SceneError)]
    for it in bad:
        _err(str(it))
    if bad:
        return 2
    planner = _load_planner(args)
    if planner is None:
        return 2
    rows = []
    for s in items:
        try:
            planner.check_scene(s)
        except SceneError as exc:
            _err(str(exc))
            return 2
        row = {**follow_scene(planner, s, args.method), "checkpoint": str(args.checkpoint)}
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


def _export(args: argparse.Namespace) -> int:
    from hatraj.core.io import write_json_atomic, write_text_atomic
    from hatraj.execution.export import joint_trajectory, motion_from_json, urscript

    try:
        text = Path(args.results).read_text()
    except OSError as exc:
        _err(f"{args.results}: {exc}")
        return 2
    rows = []
    for n, line in enumerate(text.splitlines(), 1):
        if line.strip():
            try:
                rows.append((n, json.loads(line)))
            except json.JSONDecodeError as exc:
                _err(f"{args.results}:{n}: not JSON ({exc})")
                return 2
    if not rows:
        _err(f"{args.results}: no result lines (run `hatraj plan` first)")
        return 2
    if args.scene_id is not None:
        rows = [(n, r) for n, r in rows if r.get("scene_id") == args.scene_id]
        if not rows:
            _err(f"{args.results}: no result with scene id '{args.scene_id}'")
            return 2
    if args.format == "rosbag2":
        return _export_rosbag2(args, rows)
    n, row = rows[0]
    sid = row.get("scene_id", "?")
    if row.get("trajectory") is None:
        why = row.get("failure") or "no strictly valid motion"
        _err(f"{args.results}:{n}: scene '{sid}' has no trajectory to export: {why}")
        return 2
    try:
        motion = motion_from_json(row.get("motion"), f"{args.results}:{n}: motion")
    except ValueError as exc:
        _err(str(exc))
        return 2
    if args.format == "json":
        write_json_atomic({"scene_id": sid, **joint_trajectory(motion)}, args.out)
    else:
        params = _params(args)
        if params is None:
            return 2
        ex = params.execution
        write_text_atomic(urscript(motion, ex.servoj_lookahead, ex.servoj_gain), args.out)
    dur = motion["time_from_start"][-1]
    print(
        f"hatraj export: scene '{sid}', {len(motion['positions'])} points, {dur:.2f} s, "
        f"{args.format} -> {args.out}"
    )
    return 0


def _export_rosbag2(args: argparse.Namespace, rows: list[tuple[int, dict]]) -> int:
    """Every planned motion of ``rows`` (results lines) into one rosbag2 folder."""
    import time

    from hatraj.execution.export import motion_from_json
    from hatraj.execution.rosbag import write_rosbag2

    plans, skipped = [], 0
    for n, row in rows:
        if row.get("trajectory") is None:
            skipped += 1
            continue
        try:
            plans.append(
                (row.get("scene_id", "?"), motion_from_json(row.get("motion"), f"line {n}"))
            )
        except ValueError as exc:
            _err(f"{args.results}: {exc}")
            return 2
    if not plans:
        _err(f"{args.results}: no planned motion to export (every result failed)")
        return 2
    if not args.gap >= 0:
        _err("--gap must be >= 0 (s)")
        return 2
    given = {"trajectory": args.trajectory_topic, "joint_states": args.joint_states_topic}
    topics = {k: v for k, v in given.items() if v is not None}
    try:
        out = write_rosbag2(plans, args.out, time.time_ns(), topics, args.gap)
    except (FileExistsError, OSError) as exc:
        _err(str(exc))
        return 2
    print(
        f"hatraj export: {len(plans)} motion(s) ({skipped} failed plan(s) skipped), rosbag2 "
        f"(MCAP) -> {out}"
    )
    return 0


def _method_label(row: dict) -> str:
    """How a result line was planned, for the viewer's legend: ``follow <method>`` for a
    line of ``hatraj follow``; else the sampler, ``+ RRTConnect`` when the fallback planned
    it, and the checkpoint's file name."""
    if isinstance(row.get("executed"), dict):
        name = f"follow {row.get('method') or '?'}"
    else:
        name = str(row.get("sampler") or "plan")
        if row.get("fallback_used") and name != "rrtconnect":
            name += " + RRTConnect"
    ckpt = row.get("checkpoint")
    return f"{name} ({Path(str(ckpt)).name})" if ckpt else name


def _show(args: argparse.Namespace) -> int:
    import numpy as np

    from hatraj.data.scene import SceneError, load_scenes

    try:
        items = load_scenes(args.scene)
    except (OSError, SceneError) as exc:
        _err(str(exc))
        return 2
    if args.scene_id is None:  # the first scene; the others of a JSONL file do not matter
        scene = items[0]
        if isinstance(scene, SceneError):
            _err(str(scene))
            return 2
    else:
        match = [
            it for it in items if not isinstance(it, SceneError) and it.scene_id == args.scene_id
        ]
        if not match:
            _err(f"{args.scene}: no valid scene with id '{args.scene_id}'")
            return 2
        scene = match[0]
    traj = None
    label = "plan"  # the method of the result drawn: its sampler and checkpoint
    motion_t = None  # the timed motion of the result, when it has one: played at its timing
    if args.result:
        try:
            lines = Path(args.result).read_text().splitlines()
        except OSError as exc:
            _err(str(exc))
            return 2
        for n, line in enumerate(lines, 1):
            if not line.strip():
                continue
            try:
                r = json.loads(line)
            except json.JSONDecodeError as exc:
                _err(f"{args.result}:{n}: not JSON ({exc.msg})")
                return 2
            if (
                isinstance(r, dict)
                and r.get("scene_id") == scene.scene_id
                and isinstance(r.get("executed"), dict)
            ):  # a line of `hatraj follow`: the executed motion, played at its timing
                from hatraj.execution.export import motion_from_json

                try:
                    mo = motion_from_json(r["executed"], f"{args.result}:{n}: executed")
                except ValueError as exc:
                    _err(str(exc))
                    return 2
                motion_t = (mo["time_from_start"], mo["positions"])
                traj = mo["positions"]
                label = _method_label(r)
                break
            if isinstance(r, dict) and r.get("scene_id") == scene.scene_id and r.get("trajectory"):
                label = _method_label(r)
                traj = np.asarray(r["trajectory"], dtype=object)
                try:
                    traj = traj.astype(float)
                except (TypeError, ValueError):
                    traj = None
                if traj is None or traj.ndim != 2 or traj.shape[1] != 6:
                    shape = "ragged" if traj is None else list(traj.shape)
                    _err(
                        f"{args.result}:{n}: 'trajectory' of scene '{scene.scene_id}' must "
                        f"be a [T, 6] list of joint angles (rad), got {shape}"
                    )
                    return 2
                if r.get("motion") is not None:
                    from hatraj.execution.export import motion_from_json

                    try:
                        mo = motion_from_json(r["motion"], f"{args.result}:{n}: motion")
                    except ValueError as exc:
                        _err(str(exc))
                        return 2
                    motion_t = (mo["time_from_start"], mo["positions"])
        if traj is None:
            _err(f"{args.result}: no trajectory for scene '{scene.scene_id}'")
            return 2
    params = _params(args)
    if params is None:
        return 2
    viewer_cfg, dt = params.viewer, params.jerk.dt
    if motion_t is not None:  # frames every dt of the executed motion: its real timing
        t, q = motion_t
        frames = np.append(np.arange(0.0, t[-1], dt), t[-1])
        traj = np.stack([np.interp(frames, t, q[:, j]) for j in range(6)], axis=1)
    from hatraj.robot.factory import make_collision_model

    collision = make_collision_model(params.robot, params.collision)
    # a PNG only when asked for (--out), or as the default output when there is no --html
    png = args.out if args.out is not None else (None if args.html is not None else "scene.png")
    if args.html is not None:
        from hatraj.evaluation.viewer import viewer_html, write_viewer

        try:
            html = viewer_html(
                collision, scene, {label: traj} if traj is not None else {}, dt, viewer_cfg
            )
        except ValueError as exc:
            _err(f"{args.result}: {exc}")
            return 2
        print(f"hatraj show: {write_viewer(html, args.html)}")
    if png is not None:
        from hatraj.evaluation.figures import save_figure, scene_figure

        path = save_figure(scene_figure(collision, scene, traj), png)
        print(f"hatraj show: {path}")
    return 0


def _scenes(args: argparse.Namespace) -> int:
    from hatraj.core.io import write_text_atomic
    from hatraj.data.generate import draw_scenes
    from hatraj.data.scene import scene_to_dict
    from hatraj.robot.factory import make_collision_model

    if args.n < 1:
        _err("--n must be >= 1")
        return 2
    params = _params(args)
    if params is None:
        return 2
    collision = make_collision_model(params.robot, params.collision)
    discarded: dict[str, int] = {}
    ik_cfg = None if args.raw else params.ik
    try:
        if args.moving:
            from hatraj.data.moving import draw_moving_scenes

            scenes = draw_moving_scenes(
                collision, params.scene, params.moving, args.n, args.seed, ik_cfg=ik_cfg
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
        _err(str(exc))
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
        "--family",
        choices=["nominal", "wide", "seated", "clutter", "near_start"],
        help="a shifted scene family (families: in params.yaml; docs/evaluation.md)",
    )
    g.add_argument(
        "--checkpoint",
        default=None,
        help="take the params this checkpoint carries (default: hatraj's packaged params)",
    )
    _add_params(g, "the base params")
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
    f.add_argument("--device", default="auto")
    _add_params(f, "the checkpoint's own")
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
    _add_params(p, "the checkpoint's own")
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
    _add_params(s, "the base params")
    s.add_argument("--out", default=None, help="PNG path (default scene.png unless --html)")
    s.add_argument("--html", default=None, help="interactive 3-D viewer, one offline HTML file")
    s.set_defaults(func=_show)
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
    _add_params(e, "the base params (servoj lookahead and gain)")
    e.add_argument(
        "--out", required=True, help="output file (.script or .json), or a rosbag2 folder"
    )
    e.set_defaults(func=_export)
    args = ap.parse_args(argv)
    if getattr(args, "rate", None) is not None and not args.rate > 0:
        _err("--rate must be > 0 (Hz)")
        return 2
    if getattr(args, "candidates", None) is not None and args.candidates < 1:
        _err("--candidates must be >= 1")
        return 2
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
