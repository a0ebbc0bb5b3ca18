"""``hatraj`` command line: ``hatraj scenes``, ``hatraj plan`` and ``hatraj show``.

Exit codes: 0 all scenes planned; 2 bad input (each problem reported on its own line; the
other scenes of a JSONL file are still planned and written).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

__all__ = ["main"]


def _err(msg: str) -> None:
    print(f"hatraj: error: {msg}", file=sys.stderr)


def _plan(args: argparse.Namespace) -> int:
    from hatraj.core.config import ConfigError
    from hatraj.core.io import write_text_atomic
    from hatraj.data.scene import SceneError, load_scenes
    from hatraj.planner.planner import Planner

    problems = 0
    try:
        items = load_scenes(args.scenes)
    except (OSError, SceneError) as exc:
        _err(str(exc))
        return 2
    try:
        planner = Planner.load(args.checkpoint, device=args.device, params=args.params)
    except ConfigError as exc:  # a params value: the message names section.key
        _err(f"{args.params}: {exc}")
        return 2
    except Exception as exc:  # unknown or unsafe checkpoint: one clear line
        _err(f"cannot load checkpoint {args.checkpoint}: {exc}")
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
    for s in scenes:
        r = planner.plan(
            s,
            n_candidates=args.candidates,
            sampler=args.sampler,
            steps=steps,
            seed=args.seed,
            fallback=args.fallback,
        )
        lines.append(json.dumps(r.to_json()))
    out = Path(args.out)
    write_text_atomic("".join(line + "\n" for line in lines), out)
    print(f"hatraj plan: {len(lines)} scene(s) planned, {problems} rejected -> {out}")
    return 2 if problems else 0


def _show(args: argparse.Namespace) -> int:
    import numpy as np

    from hatraj.core.config import ConfigError, check_params, load_params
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
            if isinstance(r, dict) and r.get("scene_id") == scene.scene_id and r.get("trajectory"):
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
        if traj is None:
            _err(f"{args.result}: no trajectory for scene '{scene.scene_id}'")
            return 2
    try:
        params = check_params(load_params(args.params))
    except (OSError, ConfigError) as exc:
        _err(f"{args.params}: {exc}")
        return 2
    viewer_cfg, dt = params.viewer, params.jerk.dt
    from hatraj.robot.factory import make_collision_model

    collision = make_collision_model(params.robot, params.collision)
    png = args.out if args.out is not None or args.html is None else "scene.png"
    if args.html is not None:
        from hatraj.evaluation.viewer import viewer_html, write_viewer

        label = "plan" if traj is None else Path(args.result).stem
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
    from hatraj.core.config import ConfigError, check_params, load_params
    from hatraj.core.io import write_text_atomic
    from hatraj.data.generate import draw_scenes
    from hatraj.data.scene import scene_to_dict
    from hatraj.robot.factory import make_collision_model

    if args.n < 1:
        _err("--n must be >= 1")
        return 2
    try:
        params = check_params(load_params(args.params))
        collision = make_collision_model(params.robot, params.collision)
    except (OSError, ConfigError) as exc:
        _err(str(exc))
        return 2
    try:
        scenes = draw_scenes(collision, params.scene, args.n, args.seed)
    except ValueError as exc:
        _err(str(exc))
        return 2
    text = "".join(json.dumps(scene_to_dict(s)) + "\n" for s in scenes)
    write_text_atomic(text, args.out)
    print(f"hatraj scenes: {len(scenes)} scenes (seed {args.seed}) -> {args.out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="hatraj", description="human-aware UR5 trajectories")
    sub = ap.add_subparsers(dest="cmd", required=True)
    g = sub.add_parser(
        "scenes", help="draw new scenes the way the dataset draws them (JSONL, for `plan`)"
    )
    g.add_argument("--n", type=int, default=20, help="number of scenes")
    g.add_argument("--seed", type=int, default=1, help="any seed but generate.seed: new scenes")
    g.add_argument("--params", default="params.yaml")
    g.add_argument("--out", required=True, help="scenes JSONL")
    g.set_defaults(func=_scenes)
    p = sub.add_parser("plan", help="plan trajectories for scenes (JSON or JSONL)")
    p.add_argument("scenes", help="scene JSON file or JSONL file of scenes (see README)")
    p.add_argument("--checkpoint", default="models/consistency-jerk.ckpt")
    p.add_argument("--sampler", choices=["consistency", "diffusion"], default="consistency")
    p.add_argument("--candidates", type=int, default=None, help="default: evaluate.n_candidates")
    p.add_argument(
        "--steps",
        default=None,
        help="consistency steps: M, or a comma list of timesteps like 199,132,66,0",
    )
    p.add_argument("--device", default="auto")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--fallback", choices=["rrtconnect"], default=None)
    p.add_argument("--params", default="params.yaml")
    p.add_argument("--out", required=True, help="results JSONL, one line per scene")
    p.set_defaults(func=_plan)
    s = sub.add_parser(
        "show", help="draw a scene (and a planned trajectory): PNG, or an interactive HTML viewer"
    )
    s.add_argument("scene", help="scene JSON or JSONL file")
    s.add_argument("result", nargs="?", default=None, help="results JSONL of `hatraj plan`")
    s.add_argument("--scene-id", default=None, help="which scene of a JSONL file (default: first)")
    s.add_argument("--params", default="params.yaml")
    s.add_argument("--out", default=None, help="PNG path (default scene.png unless --html)")
    s.add_argument("--html", default=None, help="interactive 3-D viewer, one offline HTML file")
    s.set_defaults(func=_show)
    args = ap.parse_args(argv)
    if getattr(args, "candidates", None) is not None and args.candidates < 1:
        _err("--candidates must be >= 1")
        return 2
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
