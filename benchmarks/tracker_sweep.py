"""How much tracker noise and latency the closed loop survives: moving scenes followed through
the observer (``observation:``) on a grid of keypoint noise x latency, with the Kalman filter
and with the raw latest frame, every run judged against the true human. Per cell: success,
contacts, the smallest true separation; a table and a heat map, and the first cell that is no
longer safe (a contact, or a true separation under ``--safe-m``).

    python benchmarks/tracker_sweep.py --n 8 --seed 9292
    python benchmarks/tracker_sweep.py --n 8 --seed 9292 --noise-cm 0,2,4 --latency-ms 0,100,200
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np
import torch

from harness import add_run_args, machine_specs, md_table, params_with, write_report
from hatraj.data.moving import draw_moving_scenes
from hatraj.evaluation.follow import follow_scene
from hatraj.planner.planner import Planner

FILTERS = {"kalman": "tracker + Kalman", "none": "tracker, raw frame"}


def floats(text: str) -> list[float]:
    """``"0,1,2"`` -> ``[0.0, 1.0, 2.0]``."""
    return [float(x) for x in text.split(",") if x.strip()]


def heat_map(cells: list[dict], noise: list[float], latency: list[float], path: Path) -> None:
    """One panel per filter: the smallest true separation (mm) per noise x latency cell,
    annotated with the success %; a contact is marked x."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(
        1, len(FILTERS), figsize=(5.2 * len(FILTERS), 4.2), squeeze=False, layout="constrained"
    )
    for ax, (key, title) in zip(axes[0], FILTERS.items(), strict=True):
        grid = np.full((len(latency), len(noise)), np.nan)
        for c in cells:
            if c["filter"] == key:
                grid[latency.index(c["latency_ms"]), noise.index(c["noise_cm"])] = (
                    1e3 * c["min_separation_m"]
                )
        im = ax.imshow(grid, origin="lower", cmap="RdYlGn", vmin=-20, vmax=40, aspect="auto")
        for c in cells:
            if c["filter"] != key:
                continue
            i, j = latency.index(c["latency_ms"]), noise.index(c["noise_cm"])
            mark = " x" if c["contacts"] else ""
            ax.text(j, i, f"{c['success']:.0f} %{mark}\n{grid[i, j]:.0f} mm", ha="center",
                    va="center", fontsize=8)  # fmt: skip
        ax.set_xticks(range(len(noise)), [f"{x:g}" for x in noise])
        ax.set_yticks(range(len(latency)), [f"{x:g}" for x in latency])
        ax.set_xlabel("keypoint noise (cm, std per axis)")
        ax.set_ylabel("latency (ms)")
        ax.set_title(title)
    fig.colorbar(im, ax=axes[0].tolist(), label="smallest true separation (mm)")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=8)
    ap.add_argument("--seed", type=int, default=9292, help="a seed never used before")
    ap.add_argument("--noise-cm", default="0,1,2,3,4")
    ap.add_argument("--latency-ms", default="0,50,100,150,200")
    ap.add_argument("--safe-m", type=float, default=0.005, help="smallest safe true separation")
    add_run_args(ap, "reports/tracker_sweep")
    args = ap.parse_args()
    params = params_with(args.params, args.set)
    planner = Planner.load(args.checkpoint, device="cpu", params=params)
    scenes = draw_moving_scenes(
        planner.collision, params.scene, params.moving, args.n, args.seed, ik_cfg=params.ik
    )
    noise, latency = floats(args.noise_cm), floats(args.latency_ms)
    obs = params.observation
    cells: list[dict] = []
    for key in FILTERS:
        for lat in latency:
            for nz in noise:
                cfg = dataclasses.replace(obs, filter=key, noise_m=nz / 100, latency_s=lat / 1e3)
                t0 = time.perf_counter()
                runs = [follow_scene(planner, s, observe=cfg) for s in scenes]
                ms = [r["ms"] for run in runs for r in run["replans"]]
                cell = {
                    "filter": key, "noise_cm": nz, "latency_ms": lat,
                    "success": 100.0 * float(np.mean([r["success"] for r in runs])),
                    "contacts": int(sum(r["contacts"] for r in runs)),
                    "min_separation_m": float(min(r["min_separation_m"] for r in runs)),
                    "replan_ms_p50": float(np.percentile(ms, 50)),
                    "replan_ms_p95": float(np.percentile(ms, 95)),
                    "failed": [r["scene_id"] for r in runs if not r["success"]],
                }  # fmt: skip
                cells.append(cell)
                print(f"{cell} ({time.perf_counter() - t0:.0f} s)", flush=True)
    unsafe = [c for c in cells if c["contacts"] or c["min_separation_m"] < args.safe_m]
    cmd = f"python benchmarks/tracker_sweep.py --n {args.n} --seed {args.seed}"
    cmd += f" --noise-cm {args.noise_cm} --latency-ms {args.latency_ms}"
    cmd += "".join(f" -S {x}" for x in args.set)
    fig = Path(args.out).with_suffix(".png")
    heat_map(cells, noise, latency, fig)

    def first_unsafe(key: str) -> str:
        bad = [c for c in unsafe if c["filter"] == key]
        if not bad:
            return f"{FILTERS[key]}: safe in every cell of the grid"
        c = min(bad, key=lambda c: (c["noise_cm"] + c["latency_ms"] / 50, c["latency_ms"]))
        return (
            f"{FILTERS[key]}: first unsafe at {c['noise_cm']:g} cm, {c['latency_ms']:g} ms "
            f"({c['contacts']} contact(s), smallest true separation "
            f"{1e3 * c['min_separation_m']:.1f} mm); unsafe cells: "
            + ", ".join(f"{u['noise_cm']:g} cm / {u['latency_ms']:g} ms" for u in bad)
        )

    lines = [
        "# Tracker noise x latency: the closed loop against the true human\n",
        f"`{cmd}` on {machine_specs()}, torch {torch.__version__}, CPU; {args.n} moving "
        f"scenes; observation otherwise as in params.yaml: rate {obs.rate_hz:g} Hz, dropout "
        f"{100 * obs.dropout:g} %, occluded {', '.join(obs.occluded_capsules) or 'none'} over "
        f"{obs.occlusion_spans or 'no spans'}, stale bound {obs.stale_s:g} s, inflation "
        f"{obs.inflate_sigma:g} sigma. Safe: 0 contacts and the smallest true separation "
        f">= {1e3 * args.safe_m:g} mm. Heat map: `{fig.name}`.\n",
        *(f"- {first_unsafe(k)}" for k in FILTERS),
        "",
        *md_table(
            ["planner sees", "noise cm", "latency ms", "success %", "contacts",
             "smallest true separation mm", "replan ms p50 / p95"],
            [[FILTERS[c["filter"]], f"{c['noise_cm']:g}", f"{c['latency_ms']:g}",
              f"{c['success']:.0f}", c["contacts"], f"{1e3 * c['min_separation_m']:.1f}",
              f"{c['replan_ms_p50']:.0f} / {c['replan_ms_p95']:.0f}"] for c in cells],
            right=1,
        ),
    ]  # fmt: skip
    write_report(args.out, lines, {"command": cmd, "cells": cells})
    print("\n".join(lines))


if __name__ == "__main__":
    main()
