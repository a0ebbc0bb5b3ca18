"""Every planner on the shifted scene families (:mod:`hatraj.data.families`), side by side.

Per scene, in turn on the same scene: the straight joint line start -> IK goal (the strict
check; *hard* scenes are those where it fails), and the user's :class:`Planner` called as
*learned alone* (``fallback="none"``), *RRTConnect alone* (``sampler="rrtconnect"``: the
same IK, checks and time law) and *default* (``planner:`` as configured). Every returned
plan is judged again: its trajectory and its executed positions by the strict verdict on the
meshes, the motion against the velocity / acceleration / jerk limits. The evaluate stage
writes the summaries into ``reports/metrics.json`` (``shifted.<family>.<call>.<key>``);
``benchmarks/shifted_scenes.py`` runs the same calls on fresh seeds with more detail.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from hatraj.core.config import Params
from hatraj.data.families import draw_family
from hatraj.data.scene import Scene
from hatraj.planner.planner import Planner, PlanResult

__all__ = [
    "CALLS",
    "call_key",
    "judge",
    "line_ok",
    "plan_family",
    "run_shifted",
    "summarize_family",
]

#: the calls compared, as keyword arguments of :meth:`Planner.plan`
CALLS: dict[str, dict[str, Any]] = {
    "learned alone": {"fallback": "none"},
    "RRTConnect alone": {"sampler": "rrtconnect"},
    "default": {},
}


def call_key(call: str) -> str:
    """``"learned alone"`` -> ``"learned_alone"`` (the metrics' key)."""
    return call.replace(" ", "_").lower()


def judge(planner: Planner, scene: Scene, res: PlanResult) -> dict[str, Any]:
    """One call's result judged again: ``valid`` when a motion is returned and its trajectory
    ``[T, 6]`` and executed positions pass the strict verdict on the meshes; ``peak_ratio``
    the largest |velocity|, |acceleration| or |jerk| over its limit (None: nothing returned)."""
    col, caps = planner.collision, scene.capsules
    ok = res.trajectory is not None and res.motion is not None
    peak = None
    if ok:
        ok = bool(col.trajectories_verdict(res.trajectory[None], caps)[0] < 0)
        m = res.motion
        ok = ok and bool(col.trajectories_verdict(m.positions[None], caps)[0] < 0)
        lim = m.limits
        jerk = np.abs(np.diff(m.accelerations, axis=0)) * m.rate_hz
        peak = max(
            float((np.abs(m.velocities) / lim["velocity"]).max()),
            float((np.abs(m.accelerations) / lim["acceleration"]).max()),
            float((jerk / lim["jerk"]).max()) if len(jerk) else 0.0,
        )
    return {
        "planned": res.trajectory is not None,
        "valid": ok,
        "peak_ratio": peak,
        "fallback": bool(res.fallback_used),
        "failure": res.failure or None,
    }


def line_ok(planner: Planner, scene: Scene, q_goal: np.ndarray | None) -> bool:
    """Whether the straight joint line start -> ``q_goal`` ``[6]`` (``T`` waypoints) passes the
    strict verdict (False without a goal)."""
    if q_goal is None:
        return False
    line = np.linspace(scene.q_start, q_goal, planner.diffusion.horizon)[None]
    return bool(planner.collision.trajectories_verdict(line, scene.capsules)[0] < 0)


def plan_family(
    planner: Planner,
    scenes: Sequence[Scene],
    calls: Mapping[str, Mapping[str, Any]] = CALLS,
    progress: Callable[[int, int], None] | None = None,
    extra: Callable[[int, Scene, dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """One row per scene: ``line_ok`` and, per call, :func:`judge` plus ``ms`` (the call's wall
    time) and ``stages`` (its stage times, ms). Scene ``i`` is planned with ``seed=i``;
    ``extra(i, scene, row)`` adds to a scene's row right after its calls."""
    rows = []
    for i, s in enumerate(scenes):
        q_goal = planner.solve_goal(s, i)  # the goal the calls aim at
        row: dict[str, Any] = {"scene_id": s.scene_id, "line_ok": line_ok(planner, s, q_goal)}
        for name, kw in calls.items():
            t = time.perf_counter()
            res = planner.plan(s, seed=i, **kw)
            ms = 1e3 * (time.perf_counter() - t)
            row[name] = {**judge(planner, s, res), "ms": ms, "stages": dict(res.timing_ms)}
        if extra is not None:
            extra(i, s, row)
        rows.append(row)
        if progress is not None:
            progress(i + 1, len(scenes))
    return rows


def _pct(xs) -> float | None:
    xs = list(xs)
    return round(100.0 * float(np.mean(xs)), 1) if xs else None


def summarize_family(rows: Sequence[Mapping[str, Any]], calls: Sequence[str] = tuple(CALLS)):
    """``{"scenes", "hard", "line", "<call>": {"success_strict", "success_strict_hard",
    "fallback", "rejected_by_meshes", "outside_limits", "time_ms_median", "time_ms_p95"}}``
    (percentages; the calls keyed ``learned_alone``, ``rrtconnect_alone``, ``default``)."""
    hard = [r for r in rows if not r["line_ok"]]
    out: dict[str, Any] = {
        "scenes": len(rows),
        "hard": len(hard),
        "line": _pct(r["line_ok"] for r in rows),
    }
    for name in calls:
        ms = np.array([r[name]["ms"] for r in rows], float)
        peaks = [r[name]["peak_ratio"] for r in rows]
        out[call_key(name)] = {
            "success_strict": _pct(r[name]["valid"] for r in rows),
            "success_strict_hard": _pct(r[name]["valid"] for r in hard),
            "fallback": _pct(r[name]["fallback"] for r in rows),
            "rejected_by_meshes": sum(r[name]["planned"] and not r[name]["valid"] for r in rows),
            "outside_limits": sum(p is not None and p > 1 + 1e-6 for p in peaks),
            "time_ms_median": round(float(np.median(ms)), 1) if len(ms) else None,
            "time_ms_p95": round(float(np.percentile(ms, 95)), 1) if len(ms) else None,
        }
    return out


def run_shifted(
    planner: Planner,
    params: Params,
    progress: Callable[[str, int, int], None] | None = None,
) -> dict[str, dict[str, Any]]:
    """The product planner on ``evaluate.shifted_scenes`` scenes of each of
    ``evaluate.shifted_families`` (drawn from ``evaluate.shifted_seed``): per family
    :func:`summarize_family` of the learned-alone, RRTConnect-alone
    and default calls (``{}`` when ``shifted_scenes`` is 0)."""
    from hatraj.data.ompl_planning import seed_ompl

    cfg = params.evaluate
    out: dict[str, dict[str, Any]] = {}
    if cfg.shifted_scenes == 0:
        return out
    seed_ompl(cfg.seed, strict=False)  # the stage seeded it for its baselines already
    for fam in cfg.shifted_families:
        scenes = draw_family(planner.collision, params, fam, cfg.shifted_scenes, cfg.shifted_seed)

        def step(done: int, total: int, fam: str = fam) -> None:
            if progress is not None:
                progress(f"shifted {fam}", done, total)

        out[fam] = summarize_family(plan_family(planner, scenes, progress=step))
    return out
