"""Shifted scene families: scenes from other distributions than the one the data is drawn from.

A planner is judged on what users bring, not on its own sampler's scenes. Each family is
drawn reproducibly from a seed, with a valid start (or, for ``near_start``, a collision-free
start at a set mesh distance from a boundary) and a goal whose max-manipulability IK
solution is valid, the way ``hatraj scenes`` keeps scenes (:func:`hatraj.data.generate.
draw_scenes`). The ranges are ``families:`` in ``params.yaml``:

- ``nominal``: the data's own distribution (``scene:``), a fresh seed;
- ``wide``: the person anywhere around the table, nearer or farther, the arm beyond the
  data's flexion / abduction / elbow ranges;
- ``seated``: a seated person (pelvis below the table top, a longer torso);
- ``clutter``: 1-3 extra obstacles the data never has: a shelf edge (a horizontal bar), a
  post, a second person's arm;
- ``near_start``: the data's humans, the start 2-12 mm (on the meshes) from the table, the
  robot itself, the human or the tool (one drawn per scene): inside the 10 mm clearance
  margin or just outside it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from hatraj.core.config import Params, SceneConfig
from hatraj.core.sections_data import FAMILIES
from hatraj.data.generate import draw_scenes
from hatraj.data.scene import Scene, human_capsules, sample_human
from hatraj.robot.boundary import config_near
from hatraj.robot.collision import CollisionModel

__all__ = ["FAMILIES", "draw_family"]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _shelf(f, rng: np.random.Generator) -> np.ndarray:
    """A horizontal bar ``[7]`` (a shelf edge) at a random azimuth, tangent to the base."""
    d, az = rng.uniform(*f.clutter_distance), rng.uniform(-math.pi, math.pi)
    c = np.array([d * math.cos(az), d * math.sin(az), rng.uniform(*f.clutter_height)])
    axis = np.array([-math.sin(az), math.cos(az), 0.0])
    half = 0.5 * rng.uniform(*f.shelf_length)
    return np.array([*(c - half * axis), *(c + half * axis), rng.uniform(*f.shelf_radius)])


def _post(f, rng: np.random.Generator) -> np.ndarray:
    """A vertical post ``[7]`` standing on the table."""
    d, az = rng.uniform(*f.clutter_distance), rng.uniform(-math.pi, math.pi)
    x, y = d * math.cos(az), d * math.sin(az)
    r = rng.uniform(*f.post_radius)
    return np.array([x, y, r, x, y, rng.uniform(*f.post_height), r])


def _second_arm(cfg: SceneConfig, f, rng: np.random.Generator) -> np.ndarray:
    """A second person's upper arm and forearm ``[2, 7]`` (their torso out of reach)."""
    other = dataclasses.replace(cfg, torso_distance=f.second_person_distance)
    caps, _, _, _ = human_capsules(other, rng)
    return caps[1:3]


def _sampler(params: Params, family: str) -> Callable[[SceneConfig, np.random.Generator], Any]:
    f = params.families
    if family != "clutter":
        return sample_human

    def clutter(cfg: SceneConfig, rng: np.random.Generator) -> dict[str, Any]:
        d = sample_human(cfg, rng)
        extra, names = [], []
        for _ in range(int(rng.integers(f.clutter_count[0], f.clutter_count[1] + 1))):
            kind = ("shelf", "post", "arm")[int(rng.integers(3))]
            if kind == "arm":
                extra += list(_second_arm(cfg, f, rng))
                names += [f"other_upper_arm_{len(names)}", f"other_forearm_{len(names) + 1}"]
            else:
                extra.append(_shelf(f, rng) if kind == "shelf" else _post(f, rng))
                names.append(f"{kind}_{len(names)}")
        d["capsules"] = np.concatenate([d["capsules"], np.asarray(extra)])
        d["capsule_names"] = list(d["capsule_names"]) + names
        return d

    return clutter


def _scene_cfg(params: Params, family: str) -> SceneConfig:
    f, s = params.families, params.scene
    if family == "wide":
        return dataclasses.replace(
            s,
            torso_distance=f.wide_torso_distance,
            torso_azimuth_deg=f.wide_torso_azimuth_deg,
            shoulder_flexion_deg=f.wide_shoulder_flexion_deg,
            shoulder_abduction_deg=f.wide_shoulder_abduction_deg,
            elbow_flexion_deg=f.wide_elbow_flexion_deg,
        )
    if family == "seated":
        return dataclasses.replace(
            s, torso_bottom_height=f.seated_torso_bottom_height, torso_length=f.seated_torso_length
        )
    return s


def draw_family(
    collision: CollisionModel,
    params: Params,
    family: str,
    n: int,
    seed: int,
    discarded: dict[str, int] | None = None,
    ik: bool = True,
) -> list[Scene]:
    """``n`` scenes of ``family`` (:data:`FAMILIES`) from ``seed``, ids
    ``<family>-<seed>-<draw>``; ``ik``: keep only goals with a valid IK solution (as the
    dataset does); ``discarded``: the skipped draws by reason."""
    if family not in FAMILIES:
        raise ValueError(f"family must be one of {', '.join(FAMILIES)}, got {family!r}")
    start = None
    start_box = collision.box(math.radians(params.scene.start_range_deg))
    if family == "near_start":
        f = params.families

        def start(caps: np.ndarray, rng: np.random.Generator) -> np.ndarray | None:
            kind = f.near_kinds[int(rng.integers(len(f.near_kinds)))]
            d = float(rng.uniform(*f.near_distance))
            return config_near(collision, caps, kind, d, rng, box=start_box)

    return draw_scenes(
        collision,
        _scene_cfg(params, family),
        n,
        seed,
        prefix=family,
        ik_cfg=params.ik if ik else None,
        discarded=discarded,
        sample=_sampler(params, family),
        start=start,
        max_draws=params.families.max_draws_per_scene * n,
    )
