"""Figures like the paper's (matplotlib, 3-D, PNG): scene, noise injection, guided diffusion
x0 chain, consistency steps, and a jerk / time comparison chart."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import torch

from hatraj.core.io import atomic_path
from hatraj.data.scene import Scene
from hatraj.learning.diffusion import add_noise
from hatraj.robot.collision import CollisionModel
from hatraj.robot.kinematics import forward_kinematics

__all__ = [
    "chain_figure",
    "comparison_figure",
    "monitor_figure",
    "noise_injection_figure",
    "save_figure",
    "scene_figure",
]

_HUMAN = {"torso": "0.55", "upper_arm": "tab:orange", "forearm": "tab:orange"}


def _capsule(ax, c: np.ndarray, color: str, alpha: float = 0.6) -> None:
    """A capsule [p1, p2, r] as a thick segment (width from the radius) with end balls."""
    p1, p2, r = c[:3], c[3:6], float(c[6])
    lw = max(1.0, 180 * r)
    ax.plot(*np.stack([p1, p2]).T, color=color, linewidth=lw, alpha=alpha, solid_capstyle="round")


def _ee_path(ax, chain, q: np.ndarray, cmap: str = "Blues") -> None:
    p = forward_kinematics(chain, q).ee_pos
    colors = plt.get_cmap(cmap)(np.linspace(0.3, 1.0, len(p)))
    ax.scatter(*p.T, c=colors, s=6, depthshade=False)


def _setup(ax, title: str) -> None:
    ax.set_title(title, fontsize=8)
    ax.set_xlim(-0.4, 1.0)
    ax.set_ylim(-0.7, 0.7)
    ax.set_zlim(-0.1, 1.1)
    ax.set_box_aspect((1.4, 1.4, 1.2))
    ax.tick_params(labelsize=5)


def _draw_scene(ax, collision: CollisionModel, scene: Scene, q_robot: np.ndarray | None) -> None:
    for name, c in zip(scene.capsule_names, scene.capsules):
        _capsule(ax, c, _HUMAN.get(name, "tab:purple"))
    if q_robot is not None:
        for c in collision.robot_capsule_features(q_robot):
            _capsule(ax, c, "0.85", alpha=0.9)
    g, R = scene.goal_position, scene.goal_rotation
    ax.scatter(*g, color="tab:green", s=20)
    for i, col in enumerate(("r", "g", "b")):
        ax.plot(*np.stack([g, g + 0.08 * R[:, i]]).T, color=col, linewidth=1.5)


def save_figure(fig, path: str | Path) -> Path:
    """Save as PNG via a temp file and rename."""
    path = Path(path)
    try:
        with atomic_path(path, ".png") as tmp:
            fig.savefig(tmp, dpi=130, bbox_inches="tight")
    finally:
        plt.close(fig)
    return path


def scene_figure(collision: CollisionModel, scene: Scene, traj: np.ndarray | None):
    """The robot (start and final configuration), torso, arm, goal pose and EE path."""
    fig = plt.figure(figsize=(5, 4.5))
    ax = fig.add_subplot(projection="3d")
    q_final = traj[-1] if traj is not None else scene.q_start
    _draw_scene(ax, collision, scene, q_final)
    for c in collision.robot_capsule_features(scene.q_start):
        _capsule(ax, c, "0.7", alpha=0.25)
    if traj is not None:
        _ee_path(ax, collision.chain, traj)
    _setup(ax, f"scene {scene.scene_id}")
    return fig


def noise_injection_figure(
    collision: CollisionModel,
    scene: Scene,
    traj: np.ndarray,
    normalizer,
    sched,
    ks: Sequence[int] = (0, 1, 24, 149, 198),
):
    """EE paths of ``noiseInjectionEqu`` applied to a dataset trajectory at several k."""
    x0 = normalizer.joints(torch.as_tensor(traj[None], dtype=torch.float32))
    fig = plt.figure(figsize=(3 * len(ks), 3))
    g = torch.Generator().manual_seed(0)
    for i, k in enumerate(ks):
        k = min(k, sched.steps - 1)
        xk = add_noise(sched, x0, torch.tensor([k]), torch.randn(x0.shape, generator=g))
        q = normalizer.joints_inv(xk)[0].double().numpy()
        ax = fig.add_subplot(1, len(ks), i + 1, projection="3d")
        _draw_scene(ax, collision, scene, None)
        _ee_path(ax, collision.chain, q)
        _setup(ax, f"k = {k + 1}")
    return fig


def chain_figure(
    collision: CollisionModel,
    scene: Scene,
    chain: np.ndarray,
    timesteps: Sequence[int],
    panels: int,
    title: str,
):
    """EE paths of clean estimates ``chain [steps, T, 6]`` at ``panels`` evenly spread steps."""
    idx = np.unique(np.linspace(0, len(chain) - 1, min(panels, len(chain))).round().astype(int))
    fig = plt.figure(figsize=(3 * len(idx), 3))
    for i, j in enumerate(idx):
        ax = fig.add_subplot(1, len(idx), i + 1, projection="3d")
        _draw_scene(ax, collision, scene, chain[j][-1])
        _ee_path(ax, collision.chain, chain[j])
        _setup(ax, f"{title}: k = {timesteps[j]}")
    return fig


def comparison_figure(summary: Mapping[str, Mapping[str, Any]], labels: Mapping[str, str]):
    """Bar charts: mean inference time, joint jerk and EE jerk per method (log scale)."""
    methods = [m for m in summary if summary[m].get("scenes")]
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.5))
    for ax, (key, title) in zip(
        axes,
        (
            ("time_ms_mean", "inference time (ms)"),
            ("joint_jerk_strict", "joint jerk (rad²/s⁶)"),
            ("ee_jerk_strict", "EE jerk (m²/s⁶)"),
        ),
    ):
        vals = [summary[m].get(key) or 0.0 for m in methods]
        ax.bar(range(len(methods)), vals, color="tab:blue")
        ax.set_xticks(
            range(len(methods)),
            [labels.get(m, m) for m in methods],
            rotation=60,
            ha="right",
            fontsize=7,
        )
        if any(v > 0 for v in vals):
            ax.set_yscale("log")
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return fig


def monitor_figure(monitor: Mapping[str, Sequence[Any]], title: str = "monitored motion"):
    """The online separation monitor of one executed motion (the ``monitor`` object of a
    ``hatraj follow --monitor`` line): the separation and the protective distance (m, at the
    closest robot-human capsule pair) and the speed override vs time (s)."""
    t = np.asarray(monitor["time"], float)
    sep = np.array([np.nan if d is None else d for d in monitor["separation"]], float)
    prot = np.asarray(monitor["protective"], float)
    s = np.asarray(monitor["override"], float)
    if not (len(t) == len(sep) == len(prot) == len(s)):
        raise ValueError("monitor: time, separation, protective and override differ in length")
    fig, (a, b) = plt.subplots(2, 1, figsize=(7, 5), sharex=True, layout="constrained")
    a.plot(t, sep, label="separation", color="tab:blue")
    a.plot(t, prot, label="protective distance", color="tab:red", ls="--")
    a.fill_between(t, 0, prot, color="tab:red", alpha=0.08)
    a.set_ylabel("m")
    a.set_ylim(0, max(0.05, float(np.nanmax(np.minimum(sep, 1.0))) * 1.05))
    a.legend(loc="upper right")
    a.set_title(title)
    b.plot(t, s, color="tab:green")
    b.set_ylim(-0.05, 1.05)
    b.set_ylabel("speed override")
    b.set_xlabel("time (s)")
    return fig
