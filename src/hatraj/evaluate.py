"""The paper's evaluation (section IV) with strict validity, baselines and relative claims.

For every test scene each method produces candidates ``[n, T, 6]``:

- paper success: final EE within ``evaluate.position_tol`` / ``orientation_tol_deg``;
- strict validity: paper success AND waypoint 0 == q_start AND joints within [-pi, pi] AND
  every densely interpolated segment valid (:mod:`hatraj.collision`, the project's one check);
- selection: the passing candidate with the highest final manipulability, for each criterion.

Per-scene time covers sampling (guidance included), the checks and the selection, after
warm-up, GPU synchronised; model loading is excluded. Baselines include their IK time.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hatraj.collision import CollisionModel
from hatraj.config import (
    EvaluateConfig,
    GenerateConfig,
    GuidanceConfig,
    IKConfig,
    JerkConfig,
    from_params,
)
from hatraj.consistency import ConsistencyDistiller
from hatraj.dataset import read_table
from hatraj.ddpm import DiffusionPlanner
from hatraj.ik import solve_ik
from hatraj.metrics import (
    ee_jerk_ms,
    ee_path_length,
    final_manipulability,
    final_pose_errors,
    joint_jerk_ms,
    select_best,
)
from hatraj.planning import plan_path
from hatraj.sampling import Condition, constraint_cost
from hatraj.scene import Scene
from hatraj.trajectory import resample_uniform

__all__ = [
    "METHOD_LABELS",
    "EvaluationRun",
    "baseline_planner",
    "check_and_select",
    "learned_planner",
    "load_test_scenes",
    "relative_claims",
    "run_evaluate",
    "run_method",
    "summarize",
]

METHOD_LABELS = {
    "diffusion_jerk": "Diffusion w/ jerk",
    "diffusion_nojerk": "Diffusion w/o jerk",
    "consistency_jerk": "Consistency w/ jerk",
    "consistency_nojerk": "Consistency w/o jerk",
    "ik_line": "IK + joint line",
    "rrtconnect": "RRTConnect + shortcut",
    "rrtstar": "RRT* (generation budget)",
}

Planner = Callable[[Scene], np.ndarray]  # scene -> candidates [n, T, 6] (rad)


def load_test_scenes(path: str | Path, limit: int = -1) -> list[Scene]:
    """Scenes of a split file (first ``limit`` rows; -1 = all)."""
    table = read_table(path)
    rows = table.to_pylist()
    if limit >= 0:
        rows = rows[:limit]
    return [
        Scene(
            scene_id=r["scene_id"],
            q_start=np.asarray(r["q_start"], float),
            goal_position=np.asarray(r["goal_position"], float),
            goal_rotation=np.asarray(r["goal_rotation"], float).reshape(3, 3),
            capsules=np.asarray(r["capsules"], float).reshape(-1, 7),
            capsule_names=list(r["capsule_names"]),
        )
        for r in rows
    ]


def check_and_select(
    collision: CollisionModel, scene: Scene, cands: np.ndarray, cfg: EvaluateConfig
) -> dict[str, Any]:
    """Checks and max-manipulability selection for candidates ``[n, T, 6]`` of one scene."""
    chain = collision.chain
    n = len(cands)
    if n == 0:
        return {
            "n": 0,
            "paper": np.zeros(0, bool),
            "strict": np.zeros(0, bool),
            "best_paper": -1,
            "best_strict": -1,
            "pos_err": np.zeros(0),
            "ang_err": np.zeros(0),
            "manip": np.zeros(0),
        }
    pe, ae = final_pose_errors(chain, cands, scene.goal_position, scene.goal_rotation)
    paper = (pe < cfg.position_tol) & (ae < math.radians(cfg.orientation_tol_deg))
    strict = paper.copy()
    strict &= np.all(cands[:, 0] == scene.q_start, axis=-1)
    strict &= np.all(np.abs(cands) <= math.pi, axis=(1, 2))
    idx = np.nonzero(strict)[0]
    if len(idx):
        strict[idx] = collision.trajectories_valid(cands[idx], scene.capsules)
    manip = final_manipulability(chain, cands)
    return {
        "n": n,
        "paper": paper,
        "strict": strict,
        "best_paper": select_best(paper, manip),
        "best_strict": select_best(strict, manip),
        "pos_err": pe,
        "ang_err": ae,
        "manip": manip,
    }


def _describe(
    collision: CollisionModel, scene: Scene, q: np.ndarray, dt: float
) -> dict[str, float]:
    chain = collision.chain
    dense = collision.densify(q[None])[0]
    return {
        "manipulability": float(final_manipulability(chain, q[None])[0]),
        "joint_jerk": float(joint_jerk_ms(q[None], dt)[0]),
        "ee_jerk": float(ee_jerk_ms(chain, q[None], dt)[0]),
        "ee_path": float(ee_path_length(chain, q[None])[0]),
        "min_clearance": float(collision.clearance(dense, scene.capsules).min()),
    }


def run_method(
    name: str,
    planner: Planner,
    scenes: list[Scene],
    collision: CollisionModel,
    cfg: EvaluateConfig,
    dt: float,
    warmup: int = 0,
    sync: Callable[[], None] | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """Plan, check and select on every scene; one result row per scene."""
    for s in scenes[: min(warmup, len(scenes))]:
        planner(s)
    rows = []
    for i, s in enumerate(scenes):
        t0 = time.perf_counter()
        cands = planner(s)
        res = check_and_select(collision, s, cands, cfg)
        if sync is not None:
            sync()
        elapsed = time.perf_counter() - t0
        row: dict[str, Any] = {
            "method": name,
            "scene_id": s.scene_id,
            "time_ms": 1e3 * elapsed,
            "n_candidates": res["n"],
            "n_pass_paper": int(res["paper"].sum()),
            "n_pass_strict": int(res["strict"].sum()),
            "success_paper": res["best_paper"] >= 0,
            "success_strict": res["best_strict"] >= 0,
        }
        for crit in ("paper", "strict"):
            b = res[f"best_{crit}"]
            desc = _describe(collision, s, cands[b], dt) if b >= 0 else {}
            for k in ("manipulability", "joint_jerk", "ee_jerk", "ee_path", "min_clearance"):
                row[f"{k}_{crit}"] = desc.get(k, float("nan"))
            row[f"position_error_{crit}"] = float(res["pos_err"][b]) if b >= 0 else float("nan")
            row[f"orientation_error_deg_{crit}"] = (
                math.degrees(float(res["ang_err"][b])) if b >= 0 else float("nan")
            )
        rows.append(row)
        if progress is not None:
            progress(name, i + 1, len(scenes))
    return rows


def _mean(values: list[float]) -> float | None:
    v = [x for x in values if x == x]  # drop NaN (failed scenes)
    return float(np.mean(v)) if v else None


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Aggregate one method's per-scene rows (failed scenes excluded from quality means)."""
    if not rows:
        return {"scenes": 0}
    t = np.array([r["time_ms"] for r in rows])
    n = np.array([max(r["n_candidates"], 1) for r in rows])
    out: dict[str, Any] = {
        "scenes": len(rows),
        "time_ms_mean": float(t.mean()),
        "time_ms_median": float(np.median(t)),
        "time_ms_p95": float(np.percentile(t, 95)),
        "success_paper": 100.0 * float(np.mean([r["success_paper"] for r in rows])),
        "success_strict": 100.0 * float(np.mean([r["success_strict"] for r in rows])),
        "pass_rate_paper": 100.0 * float(np.mean([r["n_pass_paper"] for r in rows] / n)),
        "pass_rate_strict": 100.0 * float(np.mean([r["n_pass_strict"] for r in rows] / n)),
    }
    for crit in ("paper", "strict"):
        for k in ("manipulability", "joint_jerk", "ee_jerk", "ee_path", "min_clearance"):
            out[f"{k}_{crit}"] = _mean([r[f"{k}_{crit}"] for r in rows])
    return out


def _pct(a: float | None, b: float | None) -> float | None:
    """100 * (a / b - 1), or None when undefined."""
    if a is None or b is None or b == 0:
        return None
    return 100.0 * (a / b - 1.0)


def relative_claims(summary: Mapping[str, Mapping[str, Any]]) -> dict[str, float | None]:
    """The paper's relative numbers, recomputed from this run (strict selection)."""
    g = {m: summary.get(m, {}) for m in METHOD_LABELS}

    def val(m: str, k: str) -> float | None:
        return g[m].get(k)

    out: dict[str, float | None] = {}
    for crit in ("strict", "paper"):
        for kind in ("joint_jerk", "ee_jerk"):
            k = f"{kind}_{crit}"
            red = _pct(val("diffusion_jerk", k), val("diffusion_nojerk", k))
            out[f"diffusion_{kind}_reduction_pct_{crit}"] = None if red is None else -red
            red = _pct(val("consistency_jerk", k), val("consistency_nojerk", k))
            out[f"consistency_{kind}_reduction_pct_{crit}"] = None if red is None else -red
            for v in ("jerk", "nojerk"):
                out[f"consistency_{v}_vs_teacher_{kind}_change_pct_{crit}"] = _pct(
                    val(f"consistency_{v}", k), val(f"diffusion_{v}", k)
                )
    for v in ("jerk", "nojerk"):
        red = _pct(val(f"consistency_{v}", "time_ms_mean"), val(f"diffusion_{v}", "time_ms_mean"))
        out[f"inference_time_reduction_pct_{v}"] = None if red is None else -red
    return out


# ---- planners ------------------------------------------------------------------------------
def learned_planner(
    model: DiffusionPlanner | ConsistencyDistiller,
    collision: CollisionModel,
    n: int,
    guidance: GuidanceConfig,
    seed: int,
) -> Planner:
    """Candidates from a trained model with constraint guidance, one scene per call."""
    gen_device = model.device
    generator = torch.Generator(device=gen_device).manual_seed(seed)

    def plan(scene: Scene) -> np.ndarray:
        cond = Condition.from_scenes([scene]).to(gen_device)
        cost = constraint_cost(collision, cond.repeat(n))
        res = model.sample(cond, n, cost, guidance, generator)
        q = res.trajectories[0].double().cpu().numpy()
        q[:, 0] = scene.q_start  # bit-exact start (the samplers impose it in float32)
        return q

    return plan


def baseline_planner(
    name: str,
    collision: CollisionModel,
    ik_cfg: IKConfig,
    gen: GenerateConfig,
    rrtconnect_iterations: int,
    seed: int,
) -> Planner:
    """What a user would pick instead: IK goal + straight joint line, RRTConnect + shortcut
    (first solution), or RRT* with the dataset's budget; one candidate, resampled to T."""
    rng = np.random.default_rng(seed)
    T = gen.horizon

    def plan(scene: Scene) -> np.ndarray:
        ik = solve_ik(
            collision, scene.goal_position, scene.goal_rotation, ik_cfg, rng, scene.capsules
        )
        if not ik.success:
            return np.zeros((0, T, 6))
        if name == "ik_line":
            path = np.stack([scene.q_start, ik.q])
        else:
            a, b = (ik.q, scene.q_start) if gen.plan_reversed else (scene.q_start, ik.q)
            star = name == "rrtstar"
            out = plan_path(
                collision,
                scene.capsules,
                a,
                b,
                name,
                max_iterations=gen.rrtstar_iterations if star else rrtconnect_iterations,
                range_=gen.rrtstar_range if star else 0.0,
                goal_bias=gen.goal_bias,
                shortcut=not star,
                smooth_bspline=False,
                stop_at_first=not star,
            )
            if out.path is None:
                return np.zeros((0, T, 6))
            path = out.path[::-1] if gen.plan_reversed else out.path
        traj = resample_uniform(path, T)
        traj[0], traj[-1] = scene.q_start, ik.q
        return traj[None]

    return plan


def evaluation_context(params: Mapping[str, Any]) -> dict[str, Any]:
    """Typed configs the evaluation needs, from params."""
    return {
        "cfg": from_params(EvaluateConfig, params.get("evaluate"), "evaluate"),
        "jerk": from_params(JerkConfig, params.get("jerk"), "jerk"),
        "guidance": from_params(GuidanceConfig, params.get("guidance"), "guidance"),
        "cm_guidance": from_params(
            GuidanceConfig, params.get("consistency_guidance"), "consistency_guidance"
        ),
        "ik": from_params(IKConfig, params.get("ik"), "ik"),
        "generate": from_params(GenerateConfig, params.get("generate"), "generate"),
    }


def _device(cfg: EvaluateConfig) -> torch.device:
    if cfg.device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if cfg.device == "cuda" and not torch.cuda.is_available():
        raise RuntimeError("params.yaml: evaluate.device = cuda but no CUDA device is available")
    return torch.device(cfg.device)


@dataclasses.dataclass
class EvaluationRun:
    """Everything the evaluate stage writes: per-method summaries, relative claims, per-scene
    rows, and the models and scenes (for figures)."""

    summary: dict[str, dict[str, Any]]
    claims: dict[str, float | None]
    rows: list[dict[str, Any]]
    models: dict[str, Any]
    scenes: list[Scene]
    device: str


def run_evaluate(
    params: Mapping[str, Any],
    collision: CollisionModel,
    test_path: str | Path,
    models_dir: str | Path,
    progress: Callable[[str, int, int], None] | None = None,
) -> EvaluationRun:
    """Evaluate the four learned models and the baselines on the test split."""
    from hatraj.planning import seed_ompl

    ctx = evaluation_context(params)
    cfg: EvaluateConfig = ctx["cfg"]
    dt = ctx["jerk"].dt
    device = _device(cfg)
    sync = torch.cuda.synchronize if device.type == "cuda" else None
    scenes = load_test_scenes(test_path, cfg.test_scenes)
    n_diff = len(scenes) if cfg.diffusion_scenes < 0 else min(cfg.diffusion_scenes, len(scenes))
    models_dir = Path(models_dir)
    models: dict[str, Any] = {}
    rows: list[dict[str, Any]] = []
    for kind, cls, guide, subset in (
        ("consistency", ConsistencyDistiller, ctx["cm_guidance"], scenes),
        ("diffusion", DiffusionPlanner, ctx["guidance"], scenes[:n_diff]),
    ):
        for v in ("jerk", "nojerk"):
            name = f"{kind}_{v}"
            model = cls.from_checkpoint(models_dir / f"{kind}-{v}.ckpt").to(device)
            models[name] = model
            if not subset:
                continue
            plan = learned_planner(model, collision, cfg.n_candidates, guide, cfg.seed)
            rows += run_method(name, plan, subset, collision, cfg, dt, cfg.warmup, sync, progress)
    if cfg.baselines:
        seed_ompl(cfg.seed)
    for b in cfg.baselines:
        plan = baseline_planner(
            b, collision, ctx["ik"], ctx["generate"], cfg.rrtconnect_iterations, cfg.seed
        )
        rows += run_method(b, plan, scenes, collision, cfg, dt, 0, None, progress)
    summary = {m: summarize([r for r in rows if r["method"] == m]) for m in METHOD_LABELS}
    summary = {m: s for m, s in summary.items() if s.get("scenes", 0) > 0}
    return EvaluationRun(summary, relative_claims(summary), rows, models, scenes, str(device))
