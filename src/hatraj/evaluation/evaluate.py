"""The paper's evaluation (section IV) with strict validity, baselines and relative claims.

For every test scene each method produces candidates ``[n, T, 6]``:

- paper success: final EE within ``evaluate.position_tol`` / ``orientation_tol_deg``;
- strict validity: paper success AND waypoint 0 == q_start AND joints within the robot's
  limits AND every densely interpolated segment valid (:mod:`hatraj.robot.collision`, the
  project's one check);
- selection: the passing candidate with the highest final manipulability, for each criterion.

Per-scene time covers sampling (guidance included), the checks and the selection, after
warm-up, GPU synchronised; model loading is excluded. Baselines include their IK time.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hatraj.core.config import EvaluateConfig, ExecutionConfig, Params
from hatraj.data.dataset import read_table
from hatraj.data.metrics import ee_jerk_ms, ee_path_length, final_manipulability, joint_jerk_ms
from hatraj.data.scene import Scene
from hatraj.evaluation.executed import EXECUTED_KEYS, executed_joint_jerk, executed_metrics
from hatraj.evaluation.shifted import run_shifted
from hatraj.planner.baselines import BaselinePlanner, baseline_planner
from hatraj.planner.planner import Planner, PlanResult, resolve_device
from hatraj.planner.selection import Selection, check_and_select, path_clearance
from hatraj.robot.collision import CollisionModel

__all__ = [
    "METHOD_LABELS",
    "EvaluationRun",
    "load_test_scenes",
    "paired_reduction",
    "params_baseline",
    "relative_claims",
    "run_baseline",
    "run_evaluate",
    "run_learned",
    "smoother_share",
    "success_vs_candidates",
    "summarize",
]

METHOD_LABELS = {
    "diffusion_jerk": "Diffusion w/ jerk",
    "diffusion_nojerk": "Diffusion w/o jerk",
    "consistency_jerk": "Consistency w/ jerk",
    "consistency_nojerk": "Consistency w/o jerk",
    "ik_line": "IK + joint line",
    "ik_line_refined": "IK + joint line + refinement",
    "rrtconnect": "RRTConnect + shortcut",
    "rrtstar": "RRT* (generation budget)",
}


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
        "min_clearance": path_clearance(collision, dense, scene.capsules),
    }


def _row(
    name: str,
    scene: Scene,
    collision: CollisionModel,
    chk: Selection,
    cands: np.ndarray,
    elapsed_s: float,
    dt: float,
    execution: ExecutionConfig | None = None,
) -> dict[str, Any]:
    """One result row of ``scene`` for ``name`` from fully checked candidates; with
    ``execution``, the selected (strict) trajectory's executed-motion metrics too."""
    row: dict[str, Any] = {
        "method": name,
        "scene_id": scene.scene_id,
        "time_ms": 1e3 * elapsed_s,
        "n_candidates": chk.n,
        "n_pass_paper": int(chk.paper.sum()),
        "n_pass_strict": int(chk.strict.sum()),
        "success_paper": chk.best_paper >= 0,
        "success_strict": chk.best_strict >= 0,
        "raw_position_error_median": float(np.median(chk.pos_err)) if chk.n else float("nan"),
        "raw_orientation_error_deg_median": float(np.degrees(np.median(chk.ang_err)))
        if chk.n
        else float("nan"),
        # the prior's own smoothness: every candidate, before the checks and the selection
        "candidate_joint_jerk_median": float(np.median(chk.jerk)) if chk.n else float("nan"),
        # what the paper's rule returns when manipulability ties (all candidates end at the
        # inpainted goal): any valid candidate, so their median (the product takes the
        # smoothest); needs the full checks (``full_check``), else NaN
        "valid_joint_jerk_median": float(np.median(chk.jerk[chk.strict]))
        if chk.n and chk.checked.all() and chk.strict.any()
        else float("nan"),
    }
    for crit in ("paper", "strict"):
        b = getattr(chk, f"best_{crit}")
        desc = _describe(collision, scene, cands[b], dt) if b >= 0 else {}
        for k in ("manipulability", "joint_jerk", "ee_jerk", "ee_path", "min_clearance"):
            row[f"{k}_{crit}"] = desc.get(k, float("nan"))
        if crit == "strict":  # the selected trajectory [T, 6] rad, for viewers (None: failed)
            row["trajectory_strict"] = cands[b].tolist() if b >= 0 else None
            if execution is not None:
                ex = (
                    executed_metrics(collision, cands[b], scene.capsules, execution)
                    if b >= 0
                    else dict.fromkeys(EXECUTED_KEYS, float("nan"))
                )
                row.update(ex)
        row[f"position_error_{crit}"] = float(chk.pos_err[b]) if b >= 0 else float("nan")
        row[f"orientation_error_deg_{crit}"] = (
            math.degrees(float(chk.ang_err[b])) if b >= 0 else float("nan")
        )
    return row


def _exec_jerk(chk: Selection, cands: np.ndarray, k: int, execution: ExecutionConfig):
    """The prior's smoothness as the robot runs it: the median executed joint jerk
    (:func:`executed_joint_jerk`) of the scene's first ``k`` candidates and of its first
    ``k`` strictly valid ones (candidates are independent draws, so the first k are a
    random sample; NaN where none)."""
    out = {}
    for key, rows in (
        ("exec_candidate_joint_jerk_median", np.arange(chk.n)[:k]),
        ("exec_valid_joint_jerk_median", np.nonzero(chk.strict)[0][:k]),
    ):
        jerk = executed_joint_jerk(cands[rows], execution) if len(rows) else np.zeros(0)
        jerk = jerk[np.isfinite(jerk)]
        out[key] = float(np.median(jerk)) if len(jerk) else float("nan")
    return out


def _success_at(chk: Selection, counts: tuple[int, ...]) -> dict[str, bool]:
    """Strict success with only the first ``c`` candidates, for each ``c`` of ``counts``."""
    return {f"success_strict_at_{c}": bool(chk.strict[:c].any()) for c in counts}


def run_learned(
    name: str,
    planner: Planner,
    sampler: str,
    scenes: list[Scene],
    warmup: int = 0,
    sync: Callable[[], None] | None = None,
    progress: Callable[[str, int, int], None] | None = None,
    steps: int | Sequence[int] | None = None,
) -> list[dict[str, Any]]:
    """Rows of a learned method, produced by the user's :class:`Planner` itself.

    One ``Planner.plan`` call per scene with ``full_check``: the time per scene is the
    call's own total (IK, sampling with guidance, refinement and the early-exit selection
    a user call performs, GPU synchronised), without the exhaustive checks that give the
    pass rates and the before-refinement success. ``steps``: consistency steps M or the
    timesteps (default: the checkpoint's ``distill.sample_timesteps``)."""
    for s in scenes[: min(warmup, len(scenes))]:
        planner.plan(s, sampler=sampler, steps=steps, anytime=False)
    ex = planner.exec_cfg
    rows = []
    for i, s in enumerate(scenes):
        res: PlanResult = planner.plan(
            s, sampler=sampler, full_check=True, steps=steps, anytime=False
        )
        if sync is not None:
            sync()
        elapsed = 1e-3 * res.timing_ms["total"]
        if res.selection is None:  # IK found no goal: nothing was sampled
            chk = check_and_select(
                planner.collision,
                s.q_start,
                s.goal_position,
                s.goal_rotation,
                s.capsules,
                np.zeros((0, planner.gen_cfg.horizon, 6)),
                planner.eval_cfg,
                planner.dt,
            )
            row = _row(name, s, planner.collision, chk, np.zeros((0,)), elapsed, planner.dt, ex)
        else:
            cands = _selected_candidates(res)
            row = _row(name, s, planner.collision, res.selection, cands, elapsed, planner.dt, ex)
            row.update(_success_at(res.selection, planner.eval_cfg.success_at))
            k = planner.eval_cfg.exec_jerk_candidates
            if k > 0 and res.candidates is not None and res.selection.checked.all():
                row.update(_exec_jerk(res.selection, res.candidates, k, ex))
            if res.selection_unrefined is not None:
                row["success_strict_unrefined"] = res.selection_unrefined.best_strict >= 0
            # the product's strict success includes a motion the time law could time
            row["success_strict"] = bool(row["success_strict"] and res.trajectory is not None)
        row.update({f"timing_{k}_ms": v for k, v in res.timing_ms.items()})
        rows.append(row)
        if progress is not None:
            progress(name, i + 1, len(scenes))
    return rows


def _selected_candidates(res: PlanResult) -> np.ndarray:
    """Candidates array indexable by the selection's indices (only the selected one is
    read: the others are placeholders of the right shape)."""
    chk = res.selection
    traj = res.trajectory if res.trajectory is not None else res.rejected_trajectory
    T = traj.shape[0] if traj is not None else 1
    out = np.zeros((chk.n, T, 6))
    for b in (chk.best_paper, chk.best_strict):
        if b >= 0 and traj is not None:
            out[b] = traj
    return out


def run_baseline(
    name: str,
    plan: Callable[[Scene], np.ndarray],
    scenes: list[Scene],
    collision: CollisionModel,
    cfg: EvaluateConfig,
    dt: float,
    progress: Callable[[str, int, int], None] | None = None,
    execution: ExecutionConfig | None = None,
) -> list[dict[str, Any]]:
    """Plan, check and select on every scene with a baseline; one row per scene (with
    ``execution``: the selected trajectory's executed-motion metrics, its time law's time
    added to the method's time, as the learned planner's call includes it)."""
    rows = []
    for i, s in enumerate(scenes):
        t0 = time.perf_counter()
        cands = plan(s)
        chk = check_and_select(
            collision, s.q_start, s.goal_position, s.goal_rotation, s.capsules, cands, cfg, dt
        )
        elapsed = time.perf_counter() - t0
        full = check_and_select(
            collision,
            s.q_start,
            s.goal_position,
            s.goal_rotation,
            s.capsules,
            cands,
            cfg,
            dt,
            full=True,
        )
        assert full.best_strict == chk.best_strict
        row = _row(name, s, collision, full, cands, elapsed, dt, execution)
        row["time_ms"] += row.get("exec_time_law_ms", 0.0) if chk.best_strict >= 0 else 0.0
        rows.append(row)
        if progress is not None:
            progress(name, i + 1, len(scenes))
    return rows


def _mean(values: list[float]) -> float | None:
    v = [x for x in values if x == x]  # drop NaN (failed scenes)
    return float(np.mean(v)) if v else None


def _max(values: list[float]) -> float | None:
    v = [x for x in values if x == x]
    return float(np.max(v)) if v else None


def _median(values: list[float]) -> float | None:
    v = [x for x in values if x == x]
    return float(np.median(v)) if v else None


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
        for k in ("joint_jerk", "ee_jerk"):
            out[f"{k}_median_{crit}"] = _median([r[f"{k}_{crit}"] for r in rows])
    for k in EXECUTED_KEYS:  # the executed motion of the selected (strict) trajectory
        if k in rows[0]:
            out[k] = _mean([r[k] for r in rows])
            out[f"{k}_median"] = _median([r[k] for r in rows])
            out[f"{k}_max"] = _max([r[k] for r in rows])
    if "exec_ssm_share" in rows[0]:
        done = [r["exec_ssm_share"] for r in rows if r["exec_ssm_share"] == r["exec_ssm_share"]]
        out["exec_ssm_ok_pct"] = 100.0 * float(np.mean([v >= 1.0 for v in done])) if done else None
    if "sim_contacts" in rows[0]:
        sims = [r["sim_contacts"] for r in rows if r["sim_contacts"] == r["sim_contacts"]]
        out["sim_contact_scenes"] = int(sum(v > 0 for v in sims))
    for k in (
        "raw_position_error_median",
        "raw_orientation_error_deg_median",
        "candidate_joint_jerk_median",
        "valid_joint_jerk_median",
        "exec_candidate_joint_jerk_median",
        "exec_valid_joint_jerk_median",
    ):
        vals = [r[k] for r in rows if k in r and r[k] == r[k]]
        out[k] = float(np.median(vals)) if vals else None
    extra = [k for k in rows[0] if k.startswith("success_strict_") or k.startswith("timing_")]
    for k in extra:
        vals = [float(r[k]) for r in rows if k in r]
        scale = 100.0 if k.startswith("success") else 1.0
        out[k] = scale * float(np.mean(vals)) if vals else None
    return out


def success_vs_candidates(summary: Mapping[str, Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Strict success (%) of each learned method when only the first n candidates are
    sampled, n in 1, 10, 50, 150 (rows for a DVC plot: ``candidates`` + one column per
    method)."""
    counts = sorted(
        {
            int(k.rsplit("_", 1)[1])
            for s in summary.values()
            for k in s
            if k.startswith("success_strict_at_")
        }
    )
    return [
        {"candidates": n}
        | {
            m: s.get(f"success_strict_at_{n}")
            for m, s in summary.items()
            if f"success_strict_at_{n}" in s
        }
        for n in counts
    ]


def _pct(a: float | None, b: float | None) -> float | None:
    """100 * (a / b - 1), or None when undefined."""
    if a is None or b is None or b == 0:
        return None
    return 100.0 * (a / b - 1.0)


def _scene_values(rows: list[dict[str, Any]], method: str, key: str) -> dict[str, float]:
    """``{scene_id: row[key]}`` of ``method``'s rows whose ``key`` is present (not None, NaN)."""
    return {
        r["scene_id"]: r[key]
        for r in rows
        if r["method"] == method and r.get(key) is not None and r[key] == r[key]
    }


def smoother_share(rows: list[dict[str, Any]], a: str, b: str, key: str) -> float | None:
    """% of the scenes where both ``a`` and ``b`` succeeded on which ``a``'s ``key`` is lower.

    A paired comparison on the same scenes: unlike a ratio of means, a few rough scenes cannot
    decide it (ties count half); rows without ``key`` (or NaN there) take no part."""
    va, vb = _scene_values(rows, a, key), _scene_values(rows, b, key)
    common = sorted(set(va) & set(vb))
    if not common:
        return None
    wins = [1.0 if va[i] < vb[i] else 0.5 if va[i] == vb[i] else 0.0 for i in common]
    return 100.0 * float(np.mean(wins))


def paired_reduction(rows: list[dict[str, Any]], a: str, b: str, key: str) -> float | None:
    """Median over the scenes where both ``a`` and ``b`` have ``key`` of the per-scene
    reduction ``100 * (1 - a / b)`` (%): how much smoother ``a`` is on a typical scene."""
    va, vb = _scene_values(rows, a, key), _scene_values(rows, b, key)
    common = [i for i in sorted(set(va) & set(vb)) if vb[i] > 0]
    if not common:
        return None
    return 100.0 * float(np.median([1.0 - va[i] / vb[i] for i in common]))


def relative_claims(
    summary: Mapping[str, Mapping[str, Any]], rows: list[dict[str, Any]] | None = None
) -> dict[str, float | None]:
    """The paper's relative numbers, recomputed from this run (strict and paper selection).

    ``*_reduction_pct_*``: from the means (the paper's numbers); ``*_median_reduction_*``:
    from per-scene medians; ``*_smoother_scenes_pct``: paired share of scenes (``rows``)."""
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
            km = f"{kind}_median_{crit}"
            for fam in ("diffusion", "consistency"):
                red = _pct(val(f"{fam}_jerk", km), val(f"{fam}_nojerk", km))
                out[f"{fam}_{kind}_median_reduction_pct_{crit}"] = None if red is None else -red
                if rows is not None:
                    out[f"{fam}_jerk_{kind}_smoother_scenes_pct_{crit}"] = smoother_share(
                        rows, f"{fam}_jerk", f"{fam}_nojerk", k
                    )
    if rows is not None:  # the prior itself: each scene's median candidate, paired
        for fam in ("diffusion", "consistency"):
            a, b = f"{fam}_jerk", f"{fam}_nojerk"
            for clock in ("", "exec_"):  # the 40 ms waypoint clock, the executed timing
                for k in ("candidate", "valid"):
                    key = f"{clock}{k}_joint_jerk_median"
                    out[f"{fam}_jerk_{key.removesuffix('_median')}_smoother_scenes_pct"] = (
                        smoother_share(rows, a, b, key)
                    )
                    out[f"{fam}_jerk_{key.removesuffix('_median')}_scene_reduction_pct"] = (
                        paired_reduction(rows, a, b, key)
                    )
    for v in ("jerk", "nojerk"):
        red = _pct(val(f"consistency_{v}", "time_ms_mean"), val(f"diffusion_{v}", "time_ms_mean"))
        out[f"inference_time_reduction_pct_{v}"] = None if red is None else -red
    return out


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
    shifted: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)


def params_baseline(name: str, collision: CollisionModel, params: Params) -> BaselinePlanner:
    """The baseline ``name`` configured as the evaluate stage runs it (``ik``, ``generate``,
    ``evaluate.rrtconnect_iterations`` / ``seed``, ``refine`` for the control, RRTConnect's
    extension length ``planner.fallback_range`` as the planner's fallback has it)."""
    cfg = params.evaluate
    return baseline_planner(
        name,
        collision,
        params.ik,
        params.generate,
        cfg.rrtconnect_iterations,
        cfg.seed,
        params.refine,
        rrtconnect_range=params.planner.fallback_range,
    )


def run_evaluate(
    params: Params,
    collision: CollisionModel,
    test_path: str | Path,
    models_dir: str | Path,
    progress: Callable[[str, int, int], None] | None = None,
) -> EvaluationRun:
    """Evaluate the four learned models and the baselines on the test split."""
    from hatraj.data.ompl_planning import seed_ompl

    cfg = params.evaluate
    dt = params.jerk.dt
    device = resolve_device(cfg.device, "params.yaml: evaluate.device")
    sync = torch.cuda.synchronize if device.type == "cuda" else None
    scenes = load_test_scenes(test_path, cfg.test_scenes)
    n_diff = len(scenes) if cfg.diffusion_scenes < 0 else min(cfg.diffusion_scenes, len(scenes))
    models_dir = Path(models_dir)
    models: dict[str, Any] = {}
    rows: list[dict[str, Any]] = []
    planners: dict[str, Planner] = {}
    for v in ("jerk", "nojerk"):
        planner = planners[v] = Planner.load(
            models_dir / f"consistency-{v}.ckpt", str(device), params
        )
        models[f"consistency_{v}"] = planner.consistency
        models[f"diffusion_{v}"] = planner.diffusion
        for kind, subset in (("consistency", scenes), ("diffusion", scenes[:n_diff])):
            if subset:
                warmup = cfg.warmup if kind == "consistency" else cfg.diffusion_warmup
                rows += run_learned(f"{kind}_{v}", planner, kind, subset, warmup, sync, progress)
    if cfg.baselines:
        seed_ompl(cfg.seed)
    for b in cfg.baselines:
        plan = params_baseline(b, collision, params)
        rows += run_baseline(b, plan, scenes, collision, cfg, dt, progress, params.execution)
    summary = {m: summarize([r for r in rows if r["method"] == m]) for m in METHOD_LABELS}
    summary = {m: s for m, s in summary.items() if s.get("scenes", 0) > 0}
    shifted = run_shifted(planners["jerk"], params, progress)
    return EvaluationRun(
        summary, relative_claims(summary, rows), rows, models, scenes, str(device), shifted
    )
