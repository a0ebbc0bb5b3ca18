"""Closed-loop simulation for moving humans (``hatraj follow``, the ``follow`` stage).

:func:`follow_scene` runs one moving scene at the controller rate: every
``1 / follow.rate_hz`` s it replans (:func:`hatraj.planner.replan.replan`) from what it sees
then, the new motion takes over one period later, and the commanded samples in between are
what the robot executes (a perfect joint controller). Methods:

- ``replan``: the product (keep / warm-started plan / hold / brake, every cycle);
- ``plan_once``: one plan at t = 0, executed blindly;
- ``rrtconnect``: every cycle the same loop with RRTConnect from scratch instead of the
  learned planner (no warm start; the same keep rule, time law and junctions).

:func:`dynamic_check` judges the executed motion against the human **at the same instant**
on the meshes (every controller sample and the midpoints between them): contacts (distance
<= 0 to the human or the table), clearance violations, the smallest robot-human separation.
A scene succeeds when it ends at rest within ``evaluate.position_tol`` /
``orientation_tol_deg`` of the goal at that instant, by ``scene.end_time + follow.settle_s``,
with no contact.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from hatraj.core.config import FollowConfig, MonitorConfig, ObservationConfig
from hatraj.data.observer import Observer
from hatraj.data.scene import Scene
from hatraj.execution.junction import Commanded
from hatraj.execution.monitor import SeparationMonitor
from hatraj.execution.playhead import Playhead, PlayheadTick
from hatraj.planner.planner import Planner
from hatraj.planner.replan import Replan, replan
from hatraj.robot.kinematics import forward_kinematics, rotation_angle

__all__ = [
    "DYNAMIC_KEYS",
    "METHODS",
    "dynamic_check",
    "dynamic_markdown",
    "dynamic_table",
    "follow_scene",
    "follow_scenes",
    "follow_summary",
]

METHODS = ("replan", "plan_once", "rrtconnect")
_AT_REST = 1e-3  # rad/s: the robot counts as at rest below this joint speed
_RANK = {"plan": 2, "keep": 2, "escape": 2, "hold": 1, "brake": 0}  # a replan's outcome


def _log(replans: list, warnings: list, t: float, r: Replan, period: float) -> None:
    """One replan's entry in ``replans`` and its warnings (over a period; hold / brake)."""
    replans.append(
        {
            "t": t,
            "ms": r.ms,
            "kept_previous": r.kept_previous,
            "action": r.action,
            "anticipated": r.anticipated,
        }
    )
    if r.ms > 1e3 * period:
        warnings.append(f"replan at t = {t:.1f} s took {r.ms:.0f} ms (> one period)")
    if r.failure and r.action in ("hold", "brake"):
        warnings.append(f"t = {t:.1f} s: {r.action}: {r.failure}")


def _cycle(planner: Planner, scene, t, cmd, prev, cfg, method: str, stale=False) -> Replan:
    if method == "rrtconnect":
        return replan(planner, scene, t, cmd, prev, cfg, sampler="rrtconnect", stale=stale)
    return replan(planner, scene, t, cmd, prev, cfg, stale=stale)


def follow_scene(
    planner: Planner,
    scene: Scene,
    method: str = "replan",
    cfg: FollowConfig | None = None,
    observe: ObservationConfig | None = None,
    monitor: MonitorConfig | None = None,
) -> dict[str, Any]:
    """Simulate ``scene`` closed loop with ``method`` (module doc): the JSON line of
    ``hatraj follow`` (``scene_id``, ``method``, ``success``, ``executed`` at the controller
    rate from the scene's t = 0: time, commanded positions, velocities, accelerations;
    ``replans``, ``warnings``) plus the metrics of
    :func:`dynamic_check`. ``observe``: the planner sees the human through a simulated body
    tracker (:class:`hatraj.data.observer.Observer`: noisy, late, dropped frames, filtered;
    a stale track brakes); the metrics are still judged against the true human.
    ``monitor``: a monitored cell (:func:`_follow_monitored`): the motions are timed within
    the robot's limits only and played under the online separation monitor; the row gains
    ``monitor`` (per tick: ``time``, ``override``, ``separation``, ``protective``)."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    cfg = cfg or planner.params.follow
    if monitor is not None:
        return _follow_monitored(planner, scene, method, cfg, observe, monitor)
    rate = planner.exec_cfg.rate_hz
    period = 1.0 / cfg.rate_hz
    t_end = scene.end_time + cfg.settle_s
    n_end = math.floor(t_end * rate)
    cmd = Commanded.at_rest(scene.q_start, 0, rate)
    executed: list[list[np.ndarray]] = [[], [], []]  # commanded q, qd, qdd per sample
    replans: list[dict[str, Any]] = []
    warnings: list[str] = []
    prev: Replan | None = None
    observer = Observer(scene, observe, t_end + period) if observe is not None else None
    k = 0
    while True:
        t = k * period
        i_s = cmd.index(t + period)
        if i_s > n_end:
            break
        if method != "plan_once" or k == 0:
            seen, stale = (scene, False) if observer is None else observer.seen_scene(t, period)
            r = _cycle(planner, seen, t, cmd, prev, cfg, method, stale)
            _log(replans, warnings, t, r, period)
            # the old motion runs until the switch, the new one from it
            _run(executed, cmd, r.switch)
            cmd, prev = r.commanded, r
        k += 1
        # the human has stopped and the robot's commanded motion has ended: nothing changes
        ended = not np.any(cmd.qd[-1]) and cmd.end < cmd.index(t + period)
        at_rest = len(cmd.q) == 1 or ended
        settled = prev is not None and (prev.action == "keep" or method == "plan_once")
        if t >= scene.end_time and at_rest and settled:
            break
    _run(executed, cmd, max(len(executed[0]), min(cmd.end, n_end) + 1))
    q, qd, qdd = (np.asarray(a) for a in executed)
    times = np.arange(len(q)) / rate
    metrics = dynamic_check(planner, scene, times, q, qd)
    ok = metrics["final_position_error_m"] <= planner.eval_cfg.position_tol
    ok &= metrics["final_orientation_error_deg"] <= planner.eval_cfg.orientation_tol_deg
    ok &= bool(metrics["at_rest"]) and metrics["contacts"] == 0 and times[-1] <= t_end + 1e-9
    return {
        "scene_id": scene.scene_id,
        "method": method,
        "success": bool(ok),
        "executed": {
            "time_from_start": times.tolist(),
            "positions": q.tolist(),
            "velocities": qd.tolist(),
            "accelerations": qdd.tolist(),
        },
        "replans": replans,
        "warnings": warnings,
        **metrics,
    }


def _follow_monitored(
    planner: Planner,
    scene: Scene,
    method: str,
    cfg: FollowConfig,
    observe: ObservationConfig | None,
    mcfg: MonitorConfig,
) -> dict[str, Any]:
    """:func:`follow_scene` in a monitored cell: every period a replan from what is seen
    then, at the playhead's own time (:class:`~hatraj.execution.playhead.Playhead`), timed
    without the worst-case separation bound; every controller tick the monitor scales the
    playhead's advance from the tracked human (the observer's estimate, or the truth)."""
    ex = dataclasses.replace(planner.exec_cfg, separation=False)
    rate = ex.rate_hz
    period = 1.0 / cfg.rate_hz
    t_end = scene.end_time + cfg.settle_s
    n_end = math.floor(t_end * rate)
    cmd = Commanded.at_rest(scene.q_start, 0, rate)
    head = Playhead(cmd, SeparationMonitor(planner.collision, ex, mcfg, rate))
    observer = Observer(scene, observe, t_end + period) if observe is not None else None
    ticks: list[PlayheadTick] = []
    replans: list[dict[str, Any]] = []
    warnings: list[str] = []
    prev: Replan | None = None
    around_seen = False  # the motion is planned around the person as seen, not grown
    k = 0
    while len(ticks) <= n_end:
        t = k * period
        if method != "plan_once" or k == 0:
            seen, stale = (scene, False) if observer is None else observer.seen_scene(t, period)
            sampler = "rrtconnect" if method == "rrtconnect" else "consistency"
            margin = mcfg.plan_margin  # a start inside it leaves it first (replan's escape)
            r = replan(
                planner, seen.grown(margin), t, cmd, prev, cfg, sampler, stale, at=head.time,
                execution=ex,
            )  # fmt: skip
            no_ik = (  # a plan from the switch state found no IK goal (not a way out)
                margin > 0
                and r.action in ("hold", "brake")
                and r.escape_end < 0
                and r.plan is not None
                and r.plan.q_goal is None
            )
            if no_ik or (around_seen and r.action not in ("plan", "keep")):
                # the goal has no IK solution around the grown person (a hand close to the
                # handover pose), or the motion planned so runs inside the grown person:
                # plan around the person as seen; the monitor keeps C + Z
                r2 = replan(
                    planner, seen, t, cmd, prev, cfg, sampler, stale, at=head.time, execution=ex
                )
                if r2.action in ("plan", "keep") or (
                    no_ik and _RANK[r2.action] >= _RANK[r.action]
                ):
                    r = dataclasses.replace(r2, ms=r.ms + r2.ms)
                    note = "no IK goal around the person grown by monitor.plan_margin: "
                    note += "planned around the person as seen"
                    if note not in warnings:
                        warnings.append(note)
                around_seen = r2.action in ("plan", "keep")
            elif r.action in ("plan", "keep", "escape"):
                around_seen = False
            _log(replans, warnings, t, r, period)
            head.add(r.commanded, r.escape_end)
            cmd, prev = r.commanded, r
        k += 1
        while len(ticks) <= min(n_end, math.floor(k * period * rate - 1e-9)):
            tt = len(ticks) / rate
            human = scene.at(tt).capsules if observer is None else observer.estimate(tt).capsules
            ticks.append(head.tick(human))
        last = ticks[-1]
        at_rest = head.at_end and not np.any(last.qd)
        settled = prev is not None and (prev.action == "keep" or method == "plan_once")
        if t >= scene.end_time and at_rest and settled:
            break
    q = np.array([x.q for x in ticks])
    qd = np.array([x.qd for x in ticks])
    qdd = np.array([x.qdd for x in ticks])
    times = np.arange(len(q)) / rate
    metrics = dynamic_check(planner, scene, times, q, qd)
    ok = metrics["final_position_error_m"] <= planner.eval_cfg.position_tol
    ok &= metrics["final_orientation_error_deg"] <= planner.eval_cfg.orientation_tol_deg
    ok &= bool(metrics["at_rest"]) and metrics["contacts"] == 0
    sep = [x.monitor.separation for x in ticks]
    return {
        "scene_id": scene.scene_id,
        "method": method,
        "success": bool(ok),
        "monitored": True,
        "executed": {
            "time_from_start": times.tolist(),
            "positions": q.tolist(),
            "velocities": qd.tolist(),
            "accelerations": qdd.tolist(),
        },
        "monitor": {
            "time": times.tolist(),
            "override": [x.monitor.s for x in ticks],
            "separation": [float(d) if np.isfinite(d) else None for d in sep],
            "protective": [x.monitor.protective for x in ticks],
            "v_human": [x.monitor.v_human for x in ticks],
            "v_robot": [x.monitor.v_robot for x in ticks],
            "override_rate": [x.monitor.s_dot for x in ticks],
            "stop": [bool(x.monitor.stop) for x in ticks],
            "stopping_time": [x.monitor.stopping_time for x in ticks],
        },
        "replans": replans,
        "warnings": warnings,
        **metrics,
    }


def _run(executed: list[list[np.ndarray]], cmd: Commanded, until: int) -> None:
    """Append ``cmd``'s samples from the next unexecuted one up to ``until`` (exclusive)."""
    idx = np.arange(len(executed[0]), until)
    if len(idx):
        for log, a in zip(executed, cmd.states(idx)):
            log.extend(a)


def dynamic_check(
    planner: Planner,
    scene: Scene,
    times: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray | None = None,
) -> dict[str, Any]:
    """The executed motion ``q [N, 6]`` at ``times [N]`` (s) against the human at the same
    instant, on the meshes, at every sample and midpoint: ``contacts`` (checked instants
    with a distance <= 0 to the human or the table), ``clearance_violations`` (closer than
    ``collision.clearance``), ``min_separation_m`` (robot meshes to the human's capsules),
    the final pose error to the goal at the last instant and whether it is at rest there
    (the commanded velocity ``qd [N, 6]``, else the last finite difference, below
    1e-3 rad/s)."""
    col = planner.collision
    mid_q = 0.5 * (q[1:] + q[:-1])
    mid_t = 0.5 * (times[1:] + times[:-1])
    qs = np.concatenate([q, mid_q])
    ts = np.concatenate([times, mid_t])
    contacts = violations = 0
    lower = np.empty(len(qs))
    moving = ts < scene.end_time
    for i in np.nonzero(moving)[0]:  # the human moves: one instant at a time
        caps = scene.at(float(ts[i])).capsules
        v0 = col.exact.check(qs[i : i + 1], caps, clearance=0.0)
        v1 = col.exact.check(qs[i : i + 1], caps)
        contacts += int(v0.reason[0] >= 0)
        violations += int(v1.reason[0] >= 0)
        lower[i] = _lower(col, qs[i : i + 1], caps)[0]
    still = np.nonzero(~moving)[0]
    if len(still):  # after the last keyframe: one batch
        caps = scene.at(float(scene.end_time)).capsules
        contacts += int((col.exact.check(qs[still], caps, clearance=0.0).reason >= 0).sum())
        violations += int((col.exact.check(qs[still], caps).reason >= 0).sum())
        lower[still] = _lower(col, qs[still], caps)
    # the smallest mesh separation: instants in increasing capsule lower bound, measured on
    # the meshes until no remaining bound can undercut the best
    best = math.inf
    for i in np.argsort(lower, kind="stable"):
        if lower[i] >= best:
            break
        caps = scene.at(float(ts[i])).capsules
        d = col.exact.pair_distances(qs[i : i + 1], caps)
        best = min(best, min(float(v[0]) for k, v in d.items() if "|obstacle" in k))
    end = scene.at(float(times[-1]))
    fk = forward_kinematics(col.chain, q[-1])
    pos_err = float(np.linalg.norm(fk.ee_pos - end.goal_position))
    rot_err = math.degrees(float(rotation_angle(fk.ee_rot, end.goal_rotation)))
    if qd is not None:
        speed = float(np.abs(qd[-1]).max())
    else:
        speed = np.abs(q[-1] - q[-2]).max() * planner.exec_cfg.rate_hz if len(q) > 1 else 0.0
    return {
        "contacts": contacts,
        "clearance_violations": violations,
        "min_separation_m": best,
        "final_position_error_m": pos_err,
        "final_orientation_error_deg": rot_err,
        "at_rest": bool(speed < _AT_REST),
        "duration_s": float(times[-1]),
    }


def _lower(col, q: np.ndarray, caps: np.ndarray) -> np.ndarray:
    """Capsule lower bound ``[M]`` of each configuration's distance to ``caps``."""
    env = col.fast.distances(q, caps, 10.0)[0]
    return env.reshape(len(q), -1).min(-1)


def follow_summary(rows: Sequence[dict[str, Any]]) -> dict[str, float]:
    """Aggregate metrics of one method's scenes: ``success`` (%), ``collisions`` (scenes
    with a contact), ``clearance_violation_scenes``, ``min_separation_m`` (smallest over
    scenes) and its median, ``replan_ms_p50`` / ``_p95`` / ``_max`` over every replanning
    cycle, ``planning_ms_*`` over the cycles that ran the planner (all but kept plans),
    ``kept_share`` (cycles that kept the previous plan), ``scenes``."""
    ms = np.array([r["ms"] for row in rows for r in row["replans"]], float)
    ran = np.array(  # the cycles that ran the planner (not a kept plan)
        [r["ms"] for row in rows for r in row["replans"] if r["action"] != "keep"], float
    )
    kept = np.array([r["kept_previous"] for row in rows for r in row["replans"]], bool)
    sep = np.array([row["min_separation_m"] for row in rows], float)
    return {
        "scenes": len(rows),
        "success": 100.0 * float(np.mean([row["success"] for row in rows])) if rows else 0.0,
        "collisions": int(sum(row["contacts"] > 0 for row in rows)),
        "clearance_violation_scenes": int(sum(row["clearance_violations"] > 0 for row in rows)),
        "min_separation_m": float(sep.min()) if len(sep) else math.nan,
        "min_separation_median_m": float(np.median(sep)) if len(sep) else math.nan,
        "replan_ms_p50": float(np.median(ms)) if len(ms) else math.nan,
        "replan_ms_p95": float(np.percentile(ms, 95)) if len(ms) else math.nan,
        "replan_ms_max": float(ms.max()) if len(ms) else math.nan,
        "planning_ms_p50": float(np.median(ran)) if len(ran) else math.nan,
        "planning_ms_p95": float(np.percentile(ran, 95)) if len(ran) else math.nan,
        "planning_ms_max": float(ran.max()) if len(ran) else math.nan,
        "kept_share": float(kept.mean()) if len(kept) else math.nan,
        "replans": len(ms),
    }


def follow_scenes(
    planner: Planner,
    scenes: Sequence[Scene],
    methods: Sequence[str] = METHODS,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[dict[str, list[dict[str, Any]]], dict[str, dict[str, float]]]:
    """Every scene with every method: ``(rows per method, summary per method)``; the method
    ``monitored``: ``replan`` in a monitored cell (``monitor:``, :func:`follow_scene`)."""
    rows: dict[str, list[dict[str, Any]]] = {m: [] for m in methods}
    for n, s in enumerate(scenes):
        for m in methods:
            if m == "monitored":
                rows[m].append(follow_scene(planner, s, "replan", monitor=planner.params.monitor))
            else:
                rows[m].append(follow_scene(planner, s, m))
        if progress is not None:
            progress(n + 1, len(scenes))
    return rows, {m: follow_summary(rows[m]) for m in methods}


DYNAMIC_KEYS = {
    "replan": "dynamic",
    "plan_once": "dynamic_plan_once",
    "rrtconnect": "dynamic_rrtconnect",
    "monitored": "dynamic_monitored",
}


def dynamic_markdown(summary: dict[str, dict[str, float]], machine: str, command: str) -> str:
    """The table of the ``follow`` stage (``reports/dynamic.md``)."""
    lines = [
        "# Moving humans: closed-loop replanning",
        "",
        f"Moving test scenes (`hatraj scenes --moving`), executed at the controller rate and "
        f"checked on the meshes against the human at the same instant. Machine: {machine}.",
        "",
        *dynamic_table(summary),
        "",
        f"Rerun: `{command}`",
        "",
    ]
    return "\n".join(lines)


def dynamic_table(summary: dict[str, dict[str, float]]) -> list[str]:
    """Markdown lines: one row per method of ``summary`` (keyed ``replan`` / ``plan_once`` /
    ``rrtconnect``, or by their ``reports/dynamic.json`` names) and what the columns mean."""
    names = {
        "replan": "dynamic (replanning)",
        "plan_once": "dynamic_plan_once",
        "rrtconnect": "dynamic_rrtconnect",
        "monitored": "dynamic_monitored (replanning, monitored cell)",
    }
    names |= {v: names[k] for k, v in DYNAMIC_KEYS.items()}
    lines = [
        "| method | scenes | success % | scenes with contact | clearance-violation scenes | "
        "min separation (m) | median min separation (m) | cycle p50 / p95 / max (ms) | "
        "planning cycle p50 / p95 / max (ms) | kept previous |",
        "|---|---:|---:|---:|---:|---:|---:|---|---|---:|",
    ]
    for m, s in summary.items():
        lines.append(
            f"| {names.get(m, m)} | {s['scenes']} | {s['success']:.0f} | {s['collisions']} | "
            f"{s['clearance_violation_scenes']} | {s['min_separation_m']:.3f} | "
            f"{s['min_separation_median_m']:.3f} | {s['replan_ms_p50']:.1f} / "
            f"{s['replan_ms_p95']:.0f} / {s['replan_ms_max']:.0f} | {s['planning_ms_p50']:.0f} / "
            f"{s['planning_ms_p95']:.0f} / {s['planning_ms_max']:.0f} | {s['kept_share']:.2f} |"
        )
    lines += [
        "",
        "Success: at rest within 5 cm / 10 deg of the hand-attached goal by the human's last "
        "keyframe + `follow.settle_s`, with no contact. A cycle: one replan (a kept plan "
        "included; plan_once plans once); a planning cycle: one that ran the planner (plan, "
        "hold or brake). The loop ends when the human has stopped and the robot rests.",
    ]
    return lines
