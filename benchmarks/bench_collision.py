"""Benchmark: validity checks, segment checks, torch constraint cost + gradient, IK.

Usage: python benchmarks/bench_collision.py   (single process, one core's worth of work)
"""

from __future__ import annotations

import time

import numpy as np
import torch

from harness import machine_specs
from hatraj.core.config import check_params, load_params
from hatraj.data.scene import sample_human
from hatraj.robot.collision import interpolate_segment
from hatraj.robot.factory import make_collision_model
from hatraj.robot.ik import solve_ik
from hatraj.robot.kinematics import forward_kinematics


def timeit(fn, n: int) -> float:
    fn()
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n


def main() -> None:
    torch.set_num_threads(1)
    params = check_params(load_params())
    cm = make_collision_model(params.robot, params.collision)
    scene_cfg, ik_cfg = params.scene, params.ik
    rng = np.random.default_rng(0)
    scene = sample_human(scene_cfg, rng)
    obs = scene["capsules"]
    q = rng.uniform(-np.pi, np.pi, 6)
    while not cm.is_valid(q, obs):  # a valid start: segments checked to the end
        q = rng.uniform(-np.pi, np.pi, 6)
    print(
        f"machine: {machine_specs()}, "
        f"torch threads 1, obstacles {len(obs)}, robot capsules {len(cm.caps.names)}, "
        f"self pairs {len(cm.caps.self_pairs)}"
    )
    cm.is_valid(q, obs)  # compiled verdicts: loaded (or compiled) on first use
    t = timeit(lambda: cm.is_valid(q, obs), 20000)
    print(f"validity, one valid configuration:     {t * 1e6:8.1f} us (target <= 20)")
    bad = rng.uniform(-np.pi, np.pi, (200, 6))
    bad = bad[~cm.is_valid(bad, obs)][0]
    t = timeit(lambda: cm.is_valid(bad, obs), 20000)
    print(f"validity, one invalid configuration:   {t * 1e6:8.1f} us")
    t = timeit(lambda: cm.reference_reason(q[None], obs), 500)
    print(f"  the batched numpy verdict, one config: {t * 1e6:8.1f} us (reference)")
    for span in (0.5, 1.5):
        for _ in range(1000):  # a valid segment of this span
            q2 = q + span * rng.uniform(-1, 1, 6)
            if cm.is_segment_valid(q, q2, obs):
                break
        n = len(interpolate_segment(q, q2, cm.cfg.resolution))
        t = timeit(lambda q2=q2: cm.segment_reason(q, q2, obs), 2000)
        print(
            f"valid segment, max step {np.abs(q2 - q).max():.2f} rad ({n:3d} configs): "
            f"{t * 1e6:8.1f} us = {t / n * 1e6:5.2f} us per configuration (target <= 10)"
        )
    qt = torch.tensor(rng.uniform(-np.pi, np.pi, (150, 64, 6)), dtype=torch.float32)
    ob = torch.tensor(obs, dtype=torch.float32)[None, None]

    def cost_grad():
        x = qt.clone().requires_grad_(True)
        c = cm.cost(x, ob).sum()
        c.backward()
        return x.grad

    t = timeit(cost_grad, 20)
    print(f"torch cost + grad [150, 64, 6] float32:  {t * 1e3:8.1f} ms")
    # candidate-like trajectories: 64 waypoints from a start to a goal ~2 rad away per joint
    a = rng.uniform(-1.5, 1.5, (150, 1, 6))
    b = a + rng.uniform(-1.0, 1.0, (150, 1, 6))
    trajs = a + np.linspace(0, 1, 64)[None, :, None] * (b - a)
    t = timeit(lambda: cm.trajectories_valid(trajs, obs), 3)
    print(f"dense validity of [150, 64, 6] (steps <= 0.03 rad): {t * 1e3:8.1f} ms")
    goals = []
    while len(goals) < 50:
        qq = rng.uniform(-np.pi, np.pi, 6)
        if cm.is_valid(qq):
            fk = forward_kinematics(cm.chain, qq)
            goals.append((fk.ee_pos, fk.ee_rot))
    t0 = time.perf_counter()
    ok = sum(solve_ik(cm, p, R, ik_cfg, rng).success for p, R in goals)
    t = (time.perf_counter() - t0) / len(goals)
    print(
        f"IK per reachable goal ({ik_cfg.attempts} attempts):    {t * 1e3:8.1f} ms "
        f"({ok}/{len(goals)} solved)"
    )


if __name__ == "__main__":
    main()
