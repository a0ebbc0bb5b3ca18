"""Benchmark: the fitted capsule model against the UR5's real collision meshes (coal).

Usage: python benchmarks/bench_geometry.py [--configs 2000] [--dataset data/splits]

Reports, on random configurations (and on every row of the dataset splits when present):
the fraction of mesh-valid configurations that the fast model accepts (target >= 95 %),
false "valid" verdicts (target 0), agreement of the exact check with a full coal
computation, and the time of the exact check of one selected trajectory (target <= 20 ms).

Two lines bound what any enclosing approximation can reach: the capsules alone at several
``collision.capsules_per_link`` (``--counts``), and the *inflation ceiling*: the share of
mesh-valid configurations whose mesh distance is at least the clearance + delta, i.e. what
an approximation that over-estimates the meshes by a uniform delta everywhere would accept.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import time
from pathlib import Path

import numpy as np

from hatraj.core.config import check_params, load_params
from hatraj.data.dataset import read_table, trajectories
from hatraj.data.scene import sample_human
from hatraj.robot.collision import CollisionModel
from hatraj.robot.factory import make_collision_model


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--configs", type=int, default=2000)
    ap.add_argument("--dataset", default="data/splits")
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--counts", default="2,4,8", help="capsules_per_link for the capsule sweep")
    args = ap.parse_args()
    params = check_params(load_params(args.params))
    cm = make_collision_model(params.robot, params.collision)
    caps_only = CollisionModel(cm.robot, dataclasses.replace(cm.cfg, exact_band=0.0), cm.caps)
    mesh = cm.exact
    tol = cm.cfg.clearance
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores; capsules per link "
        f"{cm.cfg.capsules_per_link}, padding {cm.cfg.capsule_padding} m, clearance {tol} m"
    )
    rng = np.random.default_rng(0)
    obs = sample_human(params.scene, rng)["capsules"]
    for label, o in (("no obstacles", None), ("one human", obs)):
        q = rng.uniform(-np.pi, np.pi, (args.configs, 6))
        full = np.min(np.stack(list(mesh.pair_distances(q, o).values())), axis=0)
        mesh_ok = full >= tol
        v = mesh.check(q, o)
        for name, model in (("capsules alone", caps_only), ("validity check", cm)):
            ok = model.is_valid(q, o)
            print(
                f"{label:13s}: mesh-valid {mesh_ok.mean():6.1%}, {name} accepts "
                f"{ok.mean():6.1%} = {(ok & mesh_ok).sum() / max(mesh_ok.sum(), 1):6.1%} "
                f"of mesh-valid (target >= 95 %), false valid {(ok & ~mesh_ok).sum()}"
            )
        print(f"{label:13s}: exact check agrees {np.mean((v.reason < 0) == mesh_ok):6.1%}")
        ceiling = ", ".join(
            f"{d * 1e3:g} mm {(full >= tol + d).sum() / max(mesh_ok.sum(), 1):6.1%}"
            for d in (0.001, 0.002, 0.005, 0.01)
        )
        print(f"{label:13s}: inflation ceiling (meshes + delta accept, of mesh-valid): {ceiling}")
        for count in (int(c) for c in args.counts.split(",") if c):
            cfg = dataclasses.replace(cm.cfg, capsules_per_link=count, exact_band=0.0)
            ok = make_collision_model(params.robot, cfg).is_valid(q, o)
            print(
                f"{label:13s}: capsules alone, {count} per link, accept "
                f"{(ok & mesh_ok).sum() / max(mesh_ok.sum(), 1):6.1%} of mesh-valid, "
                f"false valid {(ok & ~mesh_ok).sum()}"
            )
    t = time.perf_counter()
    caps_only.is_valid(q, obs)
    t_caps = (time.perf_counter() - t) / len(q)
    t = time.perf_counter()
    cm.is_valid(q, obs)
    t_fast = (time.perf_counter() - t) / len(q)
    t = time.perf_counter()
    mesh.check(q, obs)
    t_exact = (time.perf_counter() - t) / len(q)
    print(
        f"per configuration (batch {len(q)}): capsules alone {t_caps * 1e6:.1f} us, "
        f"validity check (capsules + near-miss meshes) {t_fast * 1e6:.1f} us, "
        f"exact (capsule pre-filter + coal) {t_exact * 1e6:.1f} us"
    )
    split = Path(args.dataset)
    if (split / "test.parquet").is_file():
        table = read_table(split / "test.parquet")
        trajs = trajectories(table)
        caps = [np.asarray(c, float).reshape(-1, 7) for c in table.column("capsules").to_pylist()]
        times = []
        bad = 0
        for tr, c in zip(trajs, caps):
            t = time.perf_counter()
            bad += int(cm.trajectories_verdict(tr[None], c)[0] >= 0)
            times.append(time.perf_counter() - t)
        print(
            f"exact strict check of one dataset trajectory: median {np.median(times) * 1e3:.1f}"
            f" ms, p95 {np.percentile(times, 95) * 1e3:.1f} ms (target <= 20); "
            f"{bad} of {len(trajs)} test rows fail it (target 0)"
        )
        for name in ("train", "val"):
            t2 = read_table(split / f"{name}.parquet")
            tr2 = trajectories(t2)
            c2 = [np.asarray(c, float).reshape(-1, 7) for c in t2.column("capsules").to_pylist()]
            n_wp = tr2.shape[0] * tr2.shape[1]
            fails = sum(
                int((cm.exact.check(tr2[i], c2[i]).reason >= 0).any()) for i in range(len(tr2))
            )
            ok = {
                m: np.stack([model.is_valid(tr2[i], c2[i]) for i in range(len(tr2))])
                for m, model in (("capsules alone", caps_only), ("validity check", cm))
            }
            print(
                f"{name}: {len(tr2)} rows, {n_wp} waypoints; rows with a mesh-invalid "
                f"waypoint: {fails} (target 0); "
                + "; ".join(
                    f"{m} accepts {v.mean():.1%} of the waypoints, every waypoint of "
                    f"{v.all(1).mean():.1%} of the rows"
                    for m, v in ok.items()
                )
            )


if __name__ == "__main__":
    main()
