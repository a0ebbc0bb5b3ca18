"""``hatraj show`` (a scene and a result drawn: PNG or the interactive viewer) and ``hatraj
export`` (a planned motion as URScript, JointTrajectory JSON or a ROS 2 bag)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from hatraj.cli_common import err, resolve_args_params

__all__ = ["export", "show"]


def export(args: argparse.Namespace) -> int:
    from hatraj.core.io import write_json_atomic, write_text_atomic
    from hatraj.execution.export import joint_trajectory, motion_from_json, urscript

    try:
        text = Path(args.results).read_text()
    except OSError as exc:
        err(f"{args.results}: {exc}")
        return 2
    rows = []
    for n, line in enumerate(text.splitlines(), 1):
        if line.strip():
            try:
                rows.append((n, json.loads(line)))
            except json.JSONDecodeError as exc:
                err(f"{args.results}:{n}: not JSON ({exc})")
                return 2
    if not rows:
        err(f"{args.results}: no result lines (run `hatraj plan` first)")
        return 2
    if args.scene_id is not None:
        rows = [(n, r) for n, r in rows if r.get("scene_id") == args.scene_id]
        if not rows:
            err(f"{args.results}: no result with scene id '{args.scene_id}'")
            return 2
    if args.format == "rosbag2":
        return _export_rosbag2(args, rows)
    n, row = rows[0]
    sid = row.get("scene_id", "?")
    if row.get("trajectory") is None:
        why = row.get("failure") or "no strictly valid motion"
        err(f"{args.results}:{n}: scene '{sid}' has no trajectory to export: {why}")
        return 2
    try:
        motion = motion_from_json(row.get("motion"), f"{args.results}:{n}: motion")
    except ValueError as exc:
        err(str(exc))
        return 2
    if args.format == "json":
        write_json_atomic({"scene_id": sid, **joint_trajectory(motion)}, args.out)
    else:
        params = resolve_args_params(args)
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
            err(f"{args.results}: {exc}")
            return 2
    if not plans:
        err(f"{args.results}: no planned motion to export (every result failed)")
        return 2
    if not args.gap >= 0:
        err("--gap must be >= 0 (s)")
        return 2
    given = {"trajectory": args.trajectory_topic, "joint_states": args.joint_states_topic}
    topics = {k: v for k, v in given.items() if v is not None}
    try:
        out = write_rosbag2(plans, args.out, time.time_ns(), topics, args.gap)
    except (FileExistsError, OSError) as exc:
        err(str(exc))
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
        if row.get("monitored"):
            name += ", monitored"
    else:
        name = str(row.get("sampler") or "plan")
        if row.get("fallback_used") and name != "rrtconnect":
            name += " + RRTConnect"
    ckpt = row.get("checkpoint")
    return f"{name} ({Path(str(ckpt)).name})" if ckpt else name


def show(args: argparse.Namespace) -> int:
    import numpy as np

    from hatraj.data.scene import SceneError, load_scenes

    try:
        items = load_scenes(args.scene)
    except (OSError, SceneError) as exc:
        err(str(exc))
        return 2
    if args.scene_id is None:  # the first scene; the others of a JSONL file do not matter
        scene = items[0]
        if isinstance(scene, SceneError):
            err(str(scene))
            return 2
    else:
        match = [
            it for it in items if not isinstance(it, SceneError) and it.scene_id == args.scene_id
        ]
        if not match:
            err(f"{args.scene}: no valid scene with id '{args.scene_id}'")
            return 2
        scene = match[0]
    traj = None
    label = "plan"  # the method of the result drawn: its sampler and checkpoint
    motion_t = None  # the timed motion of the result, when it has one: played at its timing
    monitor = None  # the separation monitor's record of a monitored `hatraj follow` line
    if args.result:
        try:
            lines = Path(args.result).read_text().splitlines()
        except OSError as exc:
            err(str(exc))
            return 2
        for n, line in enumerate(lines, 1):
            if not line.strip():
                continue
            try:
                r = json.loads(line)
            except json.JSONDecodeError as exc:
                err(f"{args.result}:{n}: not JSON ({exc.msg})")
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
                    err(str(exc))
                    return 2
                motion_t = (mo["time_from_start"], mo["positions"])
                traj = mo["positions"]
                label = _method_label(r)
                monitor = r.get("monitor") if isinstance(r.get("monitor"), dict) else None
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
                    err(
                        f"{args.result}:{n}: 'trajectory' of scene '{scene.scene_id}' must "
                        f"be a [T, 6] list of joint angles (rad), got {shape}"
                    )
                    return 2
                if r.get("motion") is not None:
                    from hatraj.execution.export import motion_from_json

                    try:
                        mo = motion_from_json(r["motion"], f"{args.result}:{n}: motion")
                    except ValueError as exc:
                        err(str(exc))
                        return 2
                    motion_t = (mo["time_from_start"], mo["positions"])
        if traj is None:
            err(f"{args.result}: no trajectory for scene '{scene.scene_id}'")
            return 2
    params = resolve_args_params(args)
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
            err(f"{args.result}: {exc}")
            return 2
        print(f"hatraj show: {write_viewer(html, args.html)}")
    if png is not None:
        from hatraj.evaluation.figures import save_figure, scene_figure

        path = save_figure(scene_figure(collision, scene, traj), png)
        print(f"hatraj show: {path}")
        if monitor is not None:  # a monitored cell: separation, protective distance, override
            from hatraj.evaluation.figures import monitor_figure

            side = Path(png).with_name(Path(png).stem + "_monitor.png")
            try:
                fig = monitor_figure(monitor, f"{scene.scene_id}: {label}")
            except (KeyError, TypeError, ValueError) as exc:
                err(f"{args.result}: monitor: {exc}")
                return 2
            print(f"hatraj show: {save_figure(fig, side)}")
    return 0
