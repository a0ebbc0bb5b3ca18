"""Metrics of the motion a robot runs: a selected path timed by the time law
(:func:`hatraj.execution.time_law`, the same for every method), at the controller period."""

from __future__ import annotations

import numpy as np

from hatraj.core.config import ExecutionConfig
from hatraj.data.metrics import ee_jerk_ms, joint_jerk_ms
from hatraj.execution import Motion, TimeLawError, separation_profile, time_law, timed_motion
from hatraj.execution.separation import allowed_speed
from hatraj.execution.time_law import executed_valid
from hatraj.robot.collision import CollisionModel

__all__ = ["EXECUTED_KEYS", "executed_joint_jerk", "executed_metrics", "separation_compliance"]

EXECUTED_KEYS = (
    "exec_duration_s",
    "exec_duration_unbounded_s",
    "exec_velocity_ratio",
    "exec_acceleration_ratio",
    "exec_jerk_ratio",
    "exec_joint_jerk",
    "exec_ee_jerk",
    "exec_ssm_share",
    "exec_time_law_ms",
    "exec_valid",
    "sim_max_error_rad",
    "sim_contacts",
)


def separation_compliance(
    collision: CollisionModel, motion: Motion, obstacles: np.ndarray | None, cfg: ExecutionConfig
) -> float:
    """Share of the motion's samples at which every robot capsule endpoint moves no faster
    than the strict speed-and-separation bound (no collaborative floor) allows."""
    q = motion.positions
    if len(q) < 2 or obstacles is None or len(obstacles) == 0:
        return 1.0
    p1, p2 = collision.capsules_world(q)
    pts = np.concatenate([p1, p2], axis=1)  # [N, P, 3]
    speed = np.linalg.norm(np.gradient(pts, axis=0), axis=-1).max(-1) * motion.rate_hz
    d = collision.distances(q, np.asarray(obstacles, float), threshold=10.0)
    dist = d.env.reshape(len(q), -1).min(-1)
    return float(np.mean(speed <= allowed_speed(dist, cfg, strict=True) + 1e-9))


def executed_metrics(
    collision: CollisionModel, path: np.ndarray, obstacles: np.ndarray | None, cfg: ExecutionConfig
) -> dict[str, float]:
    """``path [T, 6]`` (rad) timed with the speed-and-separation bound (when
    ``execution.separation``) and without: durations (s), peak velocity / acceleration /
    jerk over their limits, whether the executed positions pass the strict check
    (``exec_valid``, 1 / 0; :func:`hatraj.execution.timed_motion`), mean squared joint
    (rad²/s⁶) and EE (m²/s⁶) jerk of the executed positions at the controller period,
    the share of samples within the strict SSM bound, the time law's own time (ms), and
    the MuJoCo tracking of the motion
    (:func:`hatraj.execution.simulate.simulate_motion`: max joint error, physics steps in
    contact with the human or the table). NaN everywhere when it cannot be timed."""
    import time

    try:
        free = time_law(path, cfg)
    except TimeLawError:
        return dict.fromkeys(EXECUTED_KEYS, float("nan"))
    t0 = time.perf_counter()
    m, _ = timed_motion(collision, path, obstacles, cfg)
    ms = 1e3 * (time.perf_counter() - t0)
    if m is None:  # no timing keeps the clearance: report the plain one, marked invalid
        sep = separation_profile(collision, path, obstacles) if cfg.separation else None
        m = time_law(path, cfg, separation=sep)
    valid = executed_valid(collision, m, obstacles)
    from hatraj.execution.simulate import simulate_motion

    sim = simulate_motion(collision.robot, m, obstacles, cfg.sim_kp, cfg.sim_kv, cfg.sim_timestep)
    r = m.peak_ratios()
    period = 1.0 / m.rate_hz
    q = m.positions[None]
    enough = q.shape[1] >= 4
    return {
        "exec_duration_s": m.duration,
        "exec_duration_unbounded_s": free.duration,
        "exec_velocity_ratio": r["velocity"],
        "exec_acceleration_ratio": r["acceleration"],
        "exec_jerk_ratio": r["jerk"],
        "exec_joint_jerk": float(joint_jerk_ms(q, period)[0]) if enough else 0.0,
        "exec_ee_jerk": float(ee_jerk_ms(collision.chain, q, period)[0]) if enough else 0.0,
        "exec_ssm_share": separation_compliance(collision, m, obstacles, cfg),
        "exec_time_law_ms": ms,
        "exec_valid": float(valid),
        "sim_max_error_rad": sim.max_error_rad,
        "sim_contacts": float(sim.contacts),
    }


def executed_joint_jerk(paths: np.ndarray, cfg: ExecutionConfig) -> np.ndarray:
    """Mean squared joint jerk (rad²/s⁶) of each path ``[B, T, 6]`` (rad) as the robot runs
    it: timed by the time law within ``execution``'s velocity / acceleration / jerk limits
    (no speed-and-separation bound: that is the person's timing, not the path's), sampled
    at the controller period -> ``[B]``; NaN where the time law finds no timing."""
    paths = np.asarray(paths, float)
    if paths.ndim != 3 or paths.shape[-1] != 6:
        raise ValueError(f"paths must be [batch, horizon, 6], got {paths.shape}")
    out = np.full(len(paths), np.nan)
    for i, path in enumerate(paths):
        try:
            m = time_law(path, cfg)
        except TimeLawError:
            continue
        q = m.positions[None]
        out[i] = float(joint_jerk_ms(q, 1.0 / m.rate_hz)[0]) if q.shape[1] >= 4 else 0.0
    return out
