"""Benchmark: training / distillation throughput and guided inference time.

Default-config networks (random weights: timing does not depend on them) on one test-like
scene: 200-step guided DDPM vs 4-step guided consistency sampling of 150 candidates, the full
planner call (sampling + guidance + checks + selection), a batched call, and where the time
goes. Usage: python benchmarks/bench_inference.py [--device cpu|cuda] [--scenes 8]
[--params configs/paper.yaml] (the paper-scale network and batch: docs/paper_scale.md)
"""

from __future__ import annotations

import argparse
import copy
import time

import numpy as np
import torch

from harness import machine_specs
from hatraj.core.config import check_params, load_params
from hatraj.data.scene import Scene, sample_human
from hatraj.learning.consistency import ConsistencyModel, consistency_distillation_loss
from hatraj.learning.datamodule import FeatureNormalizer, collate_scenes
from hatraj.learning.ddpm import DiffusionModel, build_unet
from hatraj.learning.train import HPARAM_SECTIONS
from hatraj.planner.planner import Planner
from hatraj.robot.factory import make_collision_model


def _sync(dev: torch.device) -> None:
    if dev.type == "cuda":
        torch.cuda.synchronize()


def _time(fn, dev, reps: int) -> float:
    fn()
    _sync(dev)
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    _sync(dev)
    return (time.perf_counter() - t0) / reps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--scenes", type=int, default=8)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--params", default="params.yaml")
    args = ap.parse_args()
    dev = torch.device(args.device)
    params = load_params(args.params)
    typed = check_params(params)
    collision = make_collision_model(typed.robot, typed.collision)
    T = typed.generate.horizon
    hp = typed.sections(HPARAM_SECTIONS)
    hp.update(
        horizon=T,
        lambda_jerk=typed.jerk.lambda_jerk,
        variant="bench",
        distill=typed.section("distill"),
    )
    torch.manual_seed(0)
    net = build_unet(typed.model, T)
    norm = FeatureNormalizer()
    norm.joint_std.fill_(1.5)
    diff = DiffusionModel(net, norm, collision.chain, hp).to(dev)
    # its own copy: the consistency model freezes its teacher (the diffusion net trains here)
    cm = ConsistencyModel(copy.deepcopy(net), norm, collision.chain, hp).to(dev)
    planner = Planner(cm, diff, collision, typed)
    rng = np.random.default_rng(0)
    scfg = typed.scene
    scenes = []
    while len(scenes) < args.scenes:
        s = sample_human(scfg, rng)
        q = rng.uniform(-np.pi, np.pi, 6)
        if collision.is_valid(q, s["capsules"]):
            sc = Scene(
                f"b{len(scenes)}",
                q,
                s["goal_position"],
                s["goal_rotation"],
                s["capsules"],
                s["capsule_names"],
            )
            if planner.solve_goal(sc, 0) is not None:  # a reachable goal, as in the dataset
                scenes.append(sc)
    n = params["evaluate"]["n_candidates"]
    print(
        f"machine: {machine_specs()}, "
        f"torch {torch.__version__}, device {dev}"
        + (f" ({torch.cuda.get_device_name(dev)})" if dev.type == "cuda" else "")
        + f", threads {torch.get_num_threads()}, U-Net parameters "
        f"{sum(p.numel() for p in net.parameters()) / 1e6:.2f} M, T = {T}, n = {n}"
    )

    # training / distillation throughput
    B = params["train"]["batch_size"]
    items = []
    for i in range(B):
        s = scenes[i % len(scenes)]
        line = s.q_start + np.linspace(0, 1, T)[:, None] * (rng.uniform(-1, 1, 6))
        items.append(
            {
                "trajectory": torch.tensor(line, dtype=torch.float32),
                "q_start": torch.tensor(s.q_start, dtype=torch.float32),
                "goal_pose9": torch.tensor(s.goal_pose9, dtype=torch.float32),
                "q_goal": torch.tensor(line[-1], dtype=torch.float32),
                "capsules": torch.tensor(s.capsules, dtype=torch.float32),
            }
        )
    batch = {k: v.to(dev) for k, v in collate_scenes(items).items()}
    opt = torch.optim.AdamW(diff.net.parameters(), lr=1e-4)

    def train_step():
        loss, _ = diff.loss(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()

    t = _time(train_step, dev, args.reps)
    print(f"train step (batch {B}, jerk term on):   {t * 1e3:8.1f} ms = {B / t:8.0f} samples/s")
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as fc:
        train_step()
    print(
        f"train step FLOPs (forward + backward):  "
        f"{fc.get_total_flops() / B / 1e9:8.3f} GFLOP/sample"
    )
    opt2 = torch.optim.Adam(cm.student.parameters(), lr=1e-4)

    def distill_step():
        loss, _ = consistency_distillation_loss(cm, batch)
        opt2.zero_grad()
        loss.backward()
        opt2.step()

    t = _time(distill_step, dev, args.reps)
    print(f"distill step (batch {B}):               {t * 1e3:8.1f} ms = {B / t:8.0f} samples/s")
    with FlopCounterMode(display=False) as fc:
        distill_step()
    print(
        f"distill step FLOPs:                     "
        f"{fc.get_total_flops() / B / 1e9:8.3f} GFLOP/sample"
    )

    # inference, one scene
    s0 = scenes[0]
    planner.plan(s0, n_candidates=n, sampler="consistency", seed=0)  # warm-up
    res = [
        planner.plan(s, n_candidates=n, sampler="consistency", seed=0) for s in scenes[: args.reps]
    ]
    res = [x for x in res if "ik" in x.timing_ms]  # scenes whose goal IK cannot reach: none
    if not res:
        raise SystemExit("no benchmark scene has a reachable goal: raise --scenes")
    tot = np.median([x.timing_ms["total"] for x in res])
    parts = {
        k: np.median([x.timing_ms[k] for x in res])
        for k in ("ik", "sampling", "guidance", "refinement", "checks")
    }
    print(
        f"consistency 4-step, {n} candidates, full planner call: {tot:8.1f} ms/scene "
        f"(target CPU <= 150, GPU <= 10)"
    )
    print(
        "   where the time goes: "
        + ", ".join(f"{k} {v:.1f} ms" for k, v in parts.items())
        + " (network = sampling - guidance)"
    )
    t0 = time.perf_counter()
    rd = planner.plan(s0, n_candidates=n, sampler="diffusion", seed=0)
    t_d = time.perf_counter() - t0
    print(
        f"diffusion 200-step, {n} candidates, full planner call:  {t_d * 1e3:8.1f} ms/scene "
        f"(guidance {rd.timing_ms['guidance']:.0f} ms, checks {rd.timing_ms['checks']:.0f} ms)"
    )
    print(
        f"   consistency / diffusion time: {tot / (t_d * 1e3) * 100:.1f} % "
        f"(reduction {100 - tot / (t_d * 1e3) * 100:.1f} %)"
    )
    t0 = time.perf_counter()
    planner.plan_batch(scenes, n_candidates=n, sampler="consistency", seed=0)
    tb = time.perf_counter() - t0
    print(
        f"batched consistency, {len(scenes)} scenes x {n}: {tb * 1e3:8.1f} ms "
        f"= {len(scenes) / tb:6.1f} scenes/s (target GPU >= 100)"
    )


if __name__ == "__main__":
    main()
