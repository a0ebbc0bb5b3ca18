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

The tool (``--tool-configs``): configurations whose F/T sensor + plate cylinder lies between
the clearance and the clearance + 3 cm from a drawn human or the table (exact, coal); the
share its capsule cover accepts on its own (before any re-decision on the cylinder), beside
the capsule tool this project used before (tool0 -> EE, radius 4.5 cm), and the cover's
reach beyond the flat face, the side and the flange.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from harness import machine_specs
from hatraj.core.config import check_params, load_params
from hatraj.data.dataset import read_table, trajectories
from hatraj.data.scene import sample_human
from hatraj.robot.collision import CollisionModel
from hatraj.robot.factory import make_collision_model
from hatraj.robot.geometry import capsule_distance, cylinder_points, point_capsule_distance
from hatraj.robot.kinematics import forward_kinematics

OLD_TOOL_RADIUS = 0.045  # the capsule tool of earlier versions, for comparison only


def tool_cover_report(cm: CollisionModel, params, n_humans: int, per_human: int) -> None:
    """Acceptance of the tool's cover alone where the plate is near a human or the table."""
    import coal

    robot = cm.robot
    caps = cm.caps
    idx = np.array([i for i, n in enumerate(caps.names) if n == "tool"])
    fid = robot.model.getFrameId("tool0")
    joint = robot.model.frames[fid].parentJoint
    place = robot.model.frames[fid].placement
    R0, p0 = place.rotation, place.translation
    L, rad = robot.cfg.tool_length, robot.cfg.tool_radius
    cyl = coal.Cylinder(rad, L)
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    table = coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0)
    tol = cm.cfg.clearance
    rng = np.random.default_rng(5)
    near = {"cover": 0, "old capsule": 0, "n": 0}
    t_cover = 0.0
    for _ in range(n_humans):
        obs = sample_human(params.scene, rng)["capsules"]
        q = rng.uniform(-np.pi, np.pi, (per_human, 6))
        fk = forward_kinematics(cm.chain, q)
        Rj, oj = fk.joint_rot[:, joint], fk.joint_pos[:, joint]
        Rt = Rj @ R0  # [M, 3, 3] tool0 in the world
        base = (Rj @ p0) + oj  # [M, 3] flange centre
        centre = base + 0.5 * L * Rt[:, :, 2]
        ee = base + L * Rt[:, :, 2]
        geoms = mesh_obstacles(obs)
        t = time.perf_counter()
        p1, p2 = cm.capsules_world(q)
        t_cover += time.perf_counter() - t
        for m in range(per_human):
            tf = coal.Transform3s(Rt[m], centre[m])
            dists = []
            for g, gt in geoms:
                res.clear()
                dists.append(coal.distance(cyl, tf, g, gt, req, res))
            res.clear()
            dists.append(coal.distance(cyl, tf, table, coal.Transform3s(), req, res))
            d = min(dists)
            if not tol <= d < tol + 0.03:
                continue
            near["n"] += 1
            a, b, r = p1[m, idx], p2[m, idx], caps.radius[idx]
            cover = min(
                capsule_distance(a, b, r, o[None, :3], o[None, 3:6], o[6]).min() for o in obs
            )
            cover = min(cover, (np.minimum(a[:, 2], b[:, 2]) - r).min())
            old = min(
                float(capsule_distance(base[m], ee[m], OLD_TOOL_RADIUS, o[:3], o[3:6], o[6]))
                for o in obs
            )
            old = min(old, min(base[m, 2], ee[m, 2]) - OLD_TOOL_RADIUS)
            near["cover"] += cover >= tol
            near["old capsule"] += old >= tol
    n = max(near["n"], 1)
    print(
        f"tool near a human or the table ({near['n']} configurations, plate cylinder "
        f"{1e3 * tol:.0f}-{1e3 * (tol + 0.03):.0f} mm away, exact): the cover alone accepts "
        f"{near['cover'] / n:6.1%}, the old 4.5 cm capsule {near['old capsule'] / n:6.1%} "
        "(the validity check re-decides the rest on the cylinder)"
    )
    # the cover's reach beyond the cylinder, in tool0 coordinates
    local = [(R0.T @ (caps.p1[i] - p0), R0.T @ (caps.p2[i] - p0), caps.radius[i]) for i in idx]
    u = np.random.default_rng(1).normal(size=(4000, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    surf = np.concatenate([a + s_ * (b - a) + r * u for a, b, r in local for s_ in (0, 0.5, 1)])
    inside = cylinder_points(rad, L, 1e-3)
    d_in = np.min([point_capsule_distance(inside, a, b, np.asarray(r)) for a, b, r in local], 0)
    print(
        f"tool cover: {len(idx)} capsules; reaches {1e3 * (surf[:, 2].max() - L):.1f} mm in front "
        f"of the plate, {1e3 * (np.hypot(surf[:, 0], surf[:, 1]).max() - rad):.1f} mm beyond "
        f"the side, {1e3 * -surf[:, 2].min():.1f} mm behind the flange; every cylinder point "
        f"inside: {bool(d_in.max() <= 0)}; cover world endpoints for {n_humans * per_human} "
        f"configurations: {1e6 * t_cover / (n_humans * per_human):.1f} us each"
    )


def mesh_obstacles(obs: np.ndarray):
    """coal capsules of obstacle features ``[N, 7]`` (the exact check's own)."""
    from hatraj.robot.mesh_geometry import _obstacle_geoms

    return _obstacle_geoms(obs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--configs", type=int, default=2000)
    ap.add_argument("--dataset", default="data/splits")
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--counts", default="2,4,8", help="capsules_per_link for the capsule sweep")
    ap.add_argument("--tool-configs", type=int, default=40000, help="random q for the tool")
    args = ap.parse_args()
    params = check_params(load_params(args.params))
    cm = make_collision_model(params.robot, params.collision)
    caps_only = CollisionModel(cm.robot, dataclasses.replace(cm.cfg, exact_check=False), cm.caps)
    mesh = cm.exact
    tol = cm.cfg.clearance
    print(
        f"machine: {machine_specs()}; capsules per link "
        f"{cm.cfg.capsules_per_link}, padding {cm.cfg.capsule_padding} m, clearance {tol} m"
    )
    tool_cover_report(cm, params, 20, max(args.tool_configs // 20, 1))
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
            cfg = dataclasses.replace(cm.cfg, capsules_per_link=count, exact_check=False)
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
