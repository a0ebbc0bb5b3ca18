"""The RRT/RRT* trajectory dataset (paper section II-A), sharded, parallel and resumable.

Per scene: sample the human and goal, a valid start (uniform in +-``scene.start_range_deg`` per
joint, resampled), the max-manipulability valid IK goal, plan with OMPL RRT or RRT* (chosen
per scene by ``generate.rrt_fraction``) in the joint box +-``generate.search_range_deg``
(deg), optionally post-process, resample to ``T`` waypoints at uniform
joint-space arc length, re-validate densely, and store. Every rejection is counted by reason.

Determinism: scene ``i`` of shard ``s`` draws its numpy stream from
``SeedSequence([generate.seed, s, i])``; each shard's OMPL seed generator is reset from
``(generate.seed, s)`` before it plans (:func:`reseed_ompl`; the pool's worker processes are
reused across shards, a shard is the same as in a fresh process). So the same params give
the same dataset for any worker count, and a killed run resumes from its finished shards
(each written to a temp file and renamed).
"""

from __future__ import annotations

import hashlib
import json
import math
import multiprocessing as mp
import os
import time
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from hatraj.core.config import GenerateConfig, IKConfig, Params, SceneConfig
from hatraj.core.imports import module_closure
from hatraj.data.dataset import rows_to_table, write_table_atomic
from hatraj.data.ompl_planning import plan_path, reseed_ompl
from hatraj.data.scene import Scene, goal_pose9, sample_human
from hatraj.data.trajectory import path_length, resample_path
from hatraj.robot.boundary import config_near
from hatraj.robot.collision import REASONS, CollisionModel, RobotCapsules
from hatraj.robot.factory import make_collision_model
from hatraj.robot.ik import solve_ik

__all__ = [
    "draw_scene",
    "draw_scenes",
    "generate_scene",
    "generate_shard",
    "run_generate",
    "shard_path",
]

SECTIONS = ("robot", "collision", "scene", "ik", "generate")


def config_hash(params: Params) -> str:
    """Hash of what determines the dataset: the params sections (workers excluded) and the
    source of the modules that generate it, so a resumed run never mixes in shards made by
    other params or other code."""
    sub = params.sections(SECTIONS)
    for key in ("workers", "backend", "max_retries"):  # where it runs, not what it makes
        sub["generate"].pop(key, None)
    h = hashlib.sha256(json.dumps(sub, sort_keys=True).encode())
    for path in module_closure("hatraj.data.generate"):  # the same closure dvc.yaml lists
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def shard_path(out_dir: str | Path, shard: int) -> Path:
    return Path(out_dir) / f"shard-{shard:05d}.parquet"


def _scene_seed(seed: int, shard: int, index: int) -> int:
    return int(np.random.SeedSequence([seed, shard, index]).generate_state(1, np.uint64)[0] >> 1)


def draw_scene(
    collision: CollisionModel,
    scene_cfg: SceneConfig,
    rng: np.random.Generator,
    sample: Callable[[SceneConfig, np.random.Generator], dict[str, Any]] = sample_human,
    start: Callable[[np.ndarray, np.random.Generator], np.ndarray | None] | None = None,
) -> tuple[dict[str, Any], np.ndarray | None]:
    """A human (``sample``: :func:`hatraj.data.scene.sample_human`'s dict) and a uniformly
    drawn valid start ``q_start [6]`` rad (uniform in ``+-scene.start_range_deg`` within the
    joint limits, rejection sampling, ``scene.max_start_tries``;
    None if none), or ``start(capsules, rng)``'s. With ``scene.near_start_fraction`` > 0,
    that share of the starts is drawn ``scene.near_start_distance`` (m, on the meshes) from
    one of ``scene.near_start_kinds`` (:func:`hatraj.robot.boundary.config_near`; uniform
    where none is found); at 0 no random number is drawn for it."""
    scene = sample(scene_cfg, rng)
    box = collision.box(math.radians(scene_cfg.start_range_deg))
    if start is not None:
        return scene, start(scene["capsules"], rng)
    if scene_cfg.near_start_fraction > 0 and rng.random() < scene_cfg.near_start_fraction:
        kinds = scene_cfg.near_start_kinds
        kind = kinds[int(rng.integers(len(kinds)))]
        d = float(rng.uniform(*scene_cfg.near_start_distance))
        q = config_near(collision, scene["capsules"], kind, d, rng, box=box)
        if q is not None and collision.is_valid(q, scene["capsules"]):
            return scene, q
    for _ in range(scene_cfg.max_start_tries):
        q = rng.uniform(*box)
        if collision.is_valid(q, scene["capsules"]):
            return scene, q
    return scene, None


def draw_scenes(
    collision: CollisionModel,
    scene_cfg: SceneConfig,
    n: int,
    seed: int,
    prefix: str = "scene",
    ik_cfg: IKConfig | None = None,
    discarded: dict[str, int] | None = None,
    sample: Callable[[SceneConfig, np.random.Generator], dict[str, Any]] = sample_human,
    start: Callable[[np.ndarray, np.random.Generator], np.ndarray | None] | None = None,
    max_draws: int | None = None,
) -> list[Scene]:
    """``n`` scenes drawn as the dataset draws them (human, goal near the hand, valid start),
    from ``SeedSequence([seed, i])``: with a seed other than ``generate.seed`` they are new
    to the model. Scenes without a valid start are skipped and redrawn; with ``ik_cfg``, so
    are scenes whose goal has no valid IK solution (what the dataset keeps: ``solve_ik``
    seeded by the draw). At most ``max_draws`` draws in all (None: ``10 n``; then a
    ``ValueError`` names the params that make such scenes that rare). ``discarded``, when
    given, counts the skipped draws by reason (``start_invalid``, ``ik_not_converged``,
    ``ik_no_valid_solution``). ``sample`` and ``start``: as :func:`draw_scene`'s (the
    shifted families, :mod:`hatraj.data.families`)."""
    out: list[Scene] = []
    i = 0
    cap = 10 * n if max_draws is None else int(max_draws)
    while len(out) < n:
        if i >= cap:
            raise ValueError(
                f"only {len(out)} of {n} scenes kept in {i} draws: raise "
                "scene.max_start_tries, families.max_draws_per_scene (a shifted family) or "
                "make the human (scene.*) leave the robot more room"
            )
        rng = np.random.default_rng(np.random.SeedSequence([seed, i]))
        d, q = draw_scene(collision, scene_cfg, rng, sample, start)
        i += 1
        why = "start_invalid" if q is None else ""
        if not why and ik_cfg is not None:
            ik = solve_ik(
                collision, d["goal_position"], d["goal_rotation"], ik_cfg, rng, d["capsules"]
            )
            why = "" if ik.success else f"ik_{ik.reason}"
        if why:
            if discarded is not None:
                discarded[why] = discarded.get(why, 0) + 1
            continue
        out.append(
            Scene(
                scene_id=f"{prefix}-{seed}-{i - 1:05d}",
                q_start=q,
                goal_position=d["goal_position"],
                goal_rotation=d["goal_rotation"],
                capsules=d["capsules"],
                capsule_names=list(d["capsule_names"]),
            )
        )
    return out


def generate_scene(
    collision: CollisionModel,
    scene_cfg: SceneConfig,
    ik_cfg: IKConfig,
    gen: GenerateConfig,
    scene_id: str,
    seed: int,
) -> tuple[dict[str, Any] | None, str]:
    """One dataset row for one scene, or ``(None, rejection_reason)``."""
    rng = np.random.default_rng(seed)
    scene, q_start = draw_scene(collision, scene_cfg, rng)
    obs = scene["capsules"]
    if q_start is None:
        return None, "start_invalid"
    ik = solve_ik(collision, scene["goal_position"], scene["goal_rotation"], ik_cfg, rng, obs)
    if not ik.success:
        return None, f"ik_{ik.reason}"
    planner = "rrt" if rng.random() < gen.rrt_fraction else "rrtstar"
    a, b = (ik.q, q_start) if gen.plan_reversed else (q_start, ik.q)
    out = plan_path(
        collision,
        obs,
        a,
        b,
        planner,
        max_iterations=gen.rrt_max_iterations if planner == "rrt" else gen.rrtstar_iterations,
        range_=gen.rrt_range if planner == "rrt" else gen.rrtstar_range,
        goal_bias=gen.goal_bias,
        shortcut=gen.shortcut,
        smooth_bspline=gen.smooth_bspline,
        stop_at_first=planner == "rrt",
        box=collision.box(math.radians(gen.search_range_deg)),
    )
    if out.path is None:
        return None, f"plan_{out.reason}"
    path = out.path[::-1] if gen.plan_reversed else out.path
    traj = resample_path(path, gen.horizon, gen.resample)
    traj[0], traj[-1] = q_start, ik.q
    reason = int(collision.trajectories_verdict(traj[None], obs)[0])
    if reason >= 0:
        return None, f"resampled_{REASONS[reason]}"
    row = {
        "scene_id": scene_id,
        "planner": planner,
        "seed": seed,
        "q_start": q_start.tolist(),
        "goal_position": scene["goal_position"].tolist(),
        "goal_rotation": scene["goal_rotation"].reshape(-1).tolist(),
        "goal_pose9": goal_pose9(scene["goal_position"], scene["goal_rotation"]).tolist(),
        "q_goal": ik.q.tolist(),
        "goal_manipulability": ik.manipulability,
        "capsules": obs.tolist(),
        "capsule_names": list(scene["capsule_names"]),
        "trajectory": traj.reshape(-1).tolist(),
        "horizon": gen.horizon,
        "plan_time_s": out.plan_time_s,
        "path_length_rad": path_length(traj),
        "raw_waypoints": len(path),
    }
    return row, "ok"


def generate_shard(
    params: Params, shard: int, out_dir: str, caps: RobotCapsules | None = None
) -> dict[str, Any]:
    """Generate shard ``shard`` (scenes ``shard * shard_size ...``) into ``out_dir``.

    Any process (OMPL's seed generator is reset for the shard first); ``caps``: the robot
    capsules fitted once by the parent (fitted here when None). Returns the shard stats,
    also stored in the Parquet file's metadata."""
    gen, scene_cfg, ik_cfg = params.generate, params.scene, params.ik
    reseed_ompl(int(np.random.SeedSequence([gen.seed, shard]).generate_state(1)[0]))
    collision = make_collision_model(params.robot, params.collision, caps)
    t0 = time.perf_counter()
    first = shard * gen.shard_size
    n = min(gen.shard_size, gen.n_scenes - first)
    rows, reasons = [], Counter()
    for i in range(n):
        sid = f"g{gen.seed}-s{shard:05d}-{i:04d}"
        row, reason = generate_scene(
            collision, scene_cfg, ik_cfg, gen, sid, _scene_seed(gen.seed, shard, i)
        )
        reasons[reason] += 1
        if row is not None:
            rows.append(row)
    stats = {
        "shard": shard,
        "scenes": n,
        "kept": len(rows),
        "reasons": dict(sorted(reasons.items())),
        "planners": dict(Counter(r["planner"] for r in rows)),
        "plan_times": [r["plan_time_s"] for r in rows],
        "worker_s": time.perf_counter() - t0,  # wall time of this one-core process
        "config_hash": config_hash(params),
    }
    write_table_atomic(rows_to_table(rows, stats), shard_path(out_dir, shard))
    return stats


def _shard_stats(path: Path) -> dict[str, Any] | None:
    try:
        meta = pq.read_schema(path).metadata or {}
        return json.loads(meta[b"hatraj"])
    except (OSError, KeyError, ValueError):
        return None


def _worker(args: tuple[Params, int, str, RobotCapsules]) -> dict[str, Any]:
    return generate_shard(*args)


def _run_shards(
    params: Params,
    gen: GenerateConfig,
    todo: list[int],
    out_dir: Path,
    caps: RobotCapsules,
    workers: int,
) -> Iterator[dict[str, Any]]:
    """Shard stats as the shards finish, on the configured backend."""
    if gen.backend == "ray":
        from hatraj.data.ray_backend import ray_shards

        yield from ray_shards(
            params, todo, str(out_dir), caps, gen.workers, gen.max_retries, generate_shard
        )
        return
    ctx = mp.get_context("spawn")  # workers reused across shards: one interpreter start each
    with ctx.Pool(workers) as pool:
        yield from pool.imap_unordered(_worker, [(params, s, str(out_dir), caps) for s in todo])


def run_generate(
    params: Params,
    out_dir: str | Path,
    progress: Callable[[dict[str, Any], int, int], None] | None = None,
) -> dict[str, Any]:
    """Generate (or resume) every shard into ``out_dir``; returns the ``generate`` report.

    ``progress(stats, done, total)`` is called after each finished shard."""
    gen = params.generate
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    n_shards = math.ceil(gen.n_scenes / gen.shard_size)
    want = config_hash(params)
    for stale in out_dir.glob("shard-*.parquet"):
        idx = int(stale.stem.split("-")[1])
        st = _shard_stats(stale)
        if idx >= n_shards or st is None or st.get("config_hash") != want:
            stale.unlink()
    for tmp in out_dir.glob(".shard-*.tmp-*"):
        tmp.unlink()
    done: dict[int, dict[str, Any]] = {}
    for s in range(n_shards):
        st = _shard_stats(shard_path(out_dir, s)) if shard_path(out_dir, s).exists() else None
        if st is not None:
            done[s] = st
    todo = [s for s in range(n_shards) if s not in done]
    workers = gen.workers or os.cpu_count() or 1
    workers = max(1, min(workers, len(todo))) if todo else 1
    t0 = time.perf_counter()
    resumed = len(done)
    if todo:
        # fitted once, not once per shard
        caps = make_collision_model(params.robot, params.collision).caps
        try:
            for st in _run_shards(params, gen, todo, out_dir, caps, workers):
                done[st["shard"]] = st
                if progress is not None:
                    progress(st, len(done), n_shards)
        finally:
            for tmp in out_dir.glob(".shard-*.tmp-*"):  # left by a worker that was killed
                tmp.unlink(missing_ok=True)
    wall = time.perf_counter() - t0
    return _report([done[s] for s in range(n_shards)], wall, workers, resumed, len(todo))


def _report(
    stats: list[dict[str, Any]], wall: float, workers: int, resumed: int, ran: int
) -> dict[str, Any]:
    reasons: Counter = Counter()
    planners: Counter = Counter()
    times: list[float] = []
    cpu = 0.0
    for st in stats:
        reasons.update(st["reasons"])
        planners.update(st["planners"])
        times.extend(st["plan_times"])
        cpu += st["worker_s"]
    kept = sum(st["kept"] for st in stats)
    scenes = sum(st["scenes"] for st in stats)
    rejected = {k: v for k, v in sorted(reasons.items()) if k != "ok"}
    return {
        "scenes": scenes,
        "trajectories": kept,
        "rejected": sum(rejected.values()),
        "rejections": rejected,
        "planners": dict(sorted(planners.items())),
        "plan_time_median_s": float(np.median(times)) if times else 0.0,
        "plan_time_p95_s": float(np.percentile(times, 95)) if times else 0.0,
        "shards": len(stats),
        "shards_resumed": resumed,
        "shards_run": ran,
        "workers": workers,
        "wall_s": wall,
        "worker_s": cpu,
        # stored trajectories per core-second: over the summed time of the one-core shard
        # processes (equals wall x workers when workers <= cores)
        "trajectories_per_core_s": kept / cpu if cpu > 0 else 0.0,
    }
