"""The jerk weight of the diffusion teacher: validation MSE and the smoothness of its own
(unguided) samples vs ``jerk.lambda_jerk``.

For each lambda the ``jerk`` teacher is trained with params.yaml otherwise unchanged (same
data, seed, steps; ``--reuse LAMBDA=CKPT`` takes an existing checkpoint, e.g. the pipeline's
``models/diffusion-nojerk.ckpt`` for 0), then samples ``--candidates`` unguided 200-step
trajectories for each of the first ``--scenes`` test scenes (same seed for every row).
Reported: validation MSE, the median joint jerk of the raw samples and of the same samples
after the planner's smoothing projection (``smoothing.modes``), i.e. what the network adds
before guidance, checks and selection. Writes ``reports/jerk_weight.md`` / ``.json``::

    python benchmarks/jerk_weight.py --lam 0 --lam 1e-11 --lam 1e-10 --lam 3e-10 --lam 1e-9 \\
        --reuse 0=models/diffusion-nojerk.ckpt --reuse 1e-9=models/diffusion-jerk.ckpt
"""

from __future__ import annotations

import argparse
import copy
import json
import shlex
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml

from harness import machine_specs
from hatraj.core.config import check_params, load_params
from hatraj.core.io import write_json_atomic, write_text_atomic
from hatraj.data.metrics import ee_jerk_ms, joint_jerk_ms
from hatraj.evaluation.evaluate import load_test_scenes
from hatraj.learning.condition import Condition
from hatraj.learning.ddpm import DiffusionModel
from hatraj.learning.train import train_diffusion
from hatraj.planner.planner import Planner
from hatraj.sampling.loop import sample
from hatraj.sampling.projections import smoothing_projection


def val_mse(model: DiffusionModel, split_dir: Path, seed: int) -> float:
    """Mean noise-prediction MSE over the validation split (fixed noise and timesteps)."""
    from hatraj.learning.datamodule import TrajectoryDataModule

    dm = TrajectoryDataModule(
        split_dir,
        256,
        0,
        seed,
        residual=model.diffusion_cfg.parameterization == "residual",
        norm_eps=model.diffusion_cfg.norm_eps,
    )
    dm.setup()
    torch.manual_seed(seed)
    total, count = 0.0, 0
    model.eval()
    with torch.no_grad():
        for batch in dm.val_dataloader():
            _, info = model.loss(batch)
            n = int(batch["trajectory"].shape[0])
            total += info["loss_mse"] * n
            count += n
    return total / count


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--lam", action="append", required=True, type=float)
    ap.add_argument("--reuse", action="append", default=[], help="LAMBDA=CHECKPOINT")
    ap.add_argument("--steps", type=int, default=-1, help="train.max_steps (-1: params.yaml)")
    ap.add_argument("--scenes", type=int, default=8)
    ap.add_argument("--candidates", type=int, default=50)
    ap.add_argument("--splits", default="data/splits")
    ap.add_argument("--work", default="build/jerk_weight")
    ap.add_argument("--out", default="reports/jerk_weight")
    ap.add_argument("--append", action="store_true", help="add the rows to --out's table")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        help="SECTION.KEY=YAML_VALUE for the trained teachers, e.g. jerk.alpha_bar_power=4",
    )
    args = ap.parse_args()
    base = load_params()
    overrides = {}
    for item in args.set:
        key, value = item.split("=", 1)
        section, name = key.split(".", 1)
        if section not in base or name not in base[section]:
            ap.error(f"--set {item}: no key {key} in params.yaml")
        overrides[(section, name)] = yaml.safe_load(value)
    reuse = {float(r.split("=", 1)[0]): r.split("=", 1)[1] for r in args.reuse}
    splits = Path(args.splits)
    scenes = load_test_scenes(splits / "test.parquet", args.scenes)
    modes = base["smoothing"]["modes"]
    dt = base["jerk"]["dt"]
    results: list[dict[str, Any]] = []
    for lam in args.lam:
        tag = f"lam{lam:g}" + (f"-s{args.steps}" if args.steps > 0 else "")
        tag += "".join(f"-{n}{v}" for (_, n), v in overrides.items())
        ckpt = Path(reuse.get(lam, Path(args.work) / f"diffusion-{tag}.ckpt"))
        if not ckpt.exists():
            p = copy.deepcopy(base)
            p["jerk"]["lambda_jerk"] = lam
            for (section, name), value in overrides.items():
                p[section][name] = value
            if args.steps > 0:
                p["train"].update(max_steps=args.steps, max_epochs=100_000)  # steps decide
            print(f"[lambda {lam:g}] training the teacher", flush=True)
            train_diffusion(
                check_params(p), "jerk", splits, ckpt, Path(args.work) / f"train-{tag}"
            )
        planner = Planner.load(ckpt, device="cpu", params=base)
        teacher = planner.diffusion
        goals = [planner.solve_goal(s, base["evaluate"]["seed"]) for s in scenes]
        keep = [i for i, g in enumerate(goals) if g is not None]
        cond = Condition.from_scenes([scenes[i] for i in keep], np.stack([goals[i] for i in keep]))
        gen = torch.Generator().manual_seed(base["evaluate"]["seed"])
        res = sample(teacher, cond, args.candidates, generator=gen)
        q = res.trajectories.reshape(-1, *res.trajectories.shape[2:])
        qs = smoothing_projection(q, modes)
        raw, smooth = q.double().numpy(), qs.double().numpy()
        steps = int(torch.load(ckpt, map_location="cpu", weights_only=True)["global_step"])
        row = {
            "lambda_jerk": lam,
            "overrides": "" if lam in reuse else " ".join(args.set),
            "teacher_steps": steps,
            "checkpoint": str(ckpt),
            "val_mse": val_mse(teacher, splits, base["train"]["seed"]),
            "raw_joint_jerk_median": float(np.median(joint_jerk_ms(raw, dt))),
            "smoothed_joint_jerk_median": float(np.median(joint_jerk_ms(smooth, dt))),
            "smoothed_joint_jerk_p10": float(np.percentile(joint_jerk_ms(smooth, dt), 10)),
            "smoothed_ee_jerk_median": float(
                np.median(ee_jerk_ms(planner.collision.chain, smooth, dt))
            ),
        }
        results.append(row)
        print(row, flush=True)
    out = Path(args.out)
    cmds = []
    if args.append and out.with_suffix(".json").exists():
        old = json.loads(out.with_suffix(".json").read_text())
        results = old["rows"] + results
        cmds = old["commands"]
    machine = f"{machine_specs()}, torch {torch.__version__}, CPU"
    cmds.append(" ".join(shlex.quote(a) for a in [sys.executable.split("/")[-1], *sys.argv]))
    lines = [
        "# Jerk weight of the diffusion teacher",
        "",
        f"Teacher trained with params.yaml except `jerk.lambda_jerk`; {args.candidates} "
        f"unguided 200-step samples for each of the first {len(scenes)} test scenes, seed "
        f"{base['evaluate']['seed']}; smoothed = after the planner's {modes}-mode smoothing "
        f"projection. Machine: {machine}.",
        "",
        "Rerun (in order): " + "; ".join(f"`{c}`" for c in cmds),
        "",
        "Rows are in the order they were run; each command's rows used the params.yaml and the "
        "data of the commit that ran it (the last command's: this commit's), so compare rows "
        "of one command with each other.",
        "",
        "| lambda_jerk | other params | teacher steps | checkpoint | val MSE | "
        "raw joint jerk (median) | smoothed joint jerk (median) | smoothed joint jerk (p10) | "
        "smoothed EE jerk (median) |",
        "|---:|---|---:|---|---:|---:|---:|---:|---:|",
    ]
    for r in results:
        lines.append(
            f"| {r['lambda_jerk']:g} | {r.get('overrides') or '–'} | {r['teacher_steps']} | "
            f"`{r['checkpoint']}` | "
            f"{r['val_mse']:.4f} | "
            f"{r['raw_joint_jerk_median']:.3g} | {r['smoothed_joint_jerk_median']:.3g} | "
            f"{r['smoothed_joint_jerk_p10']:.3g} | {r['smoothed_ee_jerk_median']:.3g} |"
        )
    write_text_atomic("\n".join(lines) + "\n", out.with_suffix(".md"))
    write_json_atomic(
        {"commands": cmds, "machine": machine, "rows": results}, out.with_suffix(".json")
    )
    print(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
