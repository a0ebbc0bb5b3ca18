"""Human-aware scenes: a human as capsules (torso, upper arm, forearm), a goal near the hand.

Scene JSON (the planner's input format, see README)::

    {"scene_id": "s0", "q_start": [6 floats, rad],
     "goal_position": [3 floats, m], "goal_rotation": [[3 floats] x 3],
     "capsules": [{"name": "torso", "p1": [3], "p2": [3], "radius": 0.15}, ...]}

The human may instead be ``"human_keypoints"``: a body tracker's keypoints, fitted to
capsules (:mod:`hatraj.data.keypoints`). A moving scene adds ``"human_motion"`` and/or
``"goal_motion"`` (keyframes,
:mod:`hatraj.data.human_motion`); its ``capsules`` / ``goal_*`` are then the scene at
t = 0 (optional; when given they must equal the motion there).

:func:`scene_from_dict` validates shapes, finiteness, radius > 0, a proper rotation matrix
and q_start within the joint limits, raising :class:`SceneError` naming the field.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from hatraj.core.config import SceneConfig
from hatraj.data.human_motion import GoalMotion, HumanMotion
from hatraj.data.keypoints import KeypointError, parse_keypoints
from hatraj.robot.ur5 import DOF

__all__ = [
    "HumanTorso",
    "Scene",
    "SceneError",
    "goal_at_hand",
    "goal_pose9",
    "human_capsules",
    "human_pose",
    "load_scenes",
    "sample_human",
    "scene_from_dict",
    "scene_to_dict",
]


class SceneError(ValueError):
    """A scene description is malformed; the message names the field and the fix."""


@dataclasses.dataclass
class Scene:
    """One planning problem. ``capsules [N, 7]`` = ``[p1, p2, radius]`` per obstacle (m)."""

    scene_id: str
    q_start: np.ndarray  # [6] rad
    goal_position: np.ndarray  # [3] m
    goal_rotation: np.ndarray  # [3, 3]
    capsules: np.ndarray  # [N, 7]
    capsule_names: list[str]
    human_motion: HumanMotion | None = None  # capsules over time (None: static)
    goal_motion: GoalMotion | None = None  # the goal over time (None: static)

    @property
    def goal_pose9(self) -> np.ndarray:
        """The model's 9-D goal condition: position + first two rotation columns."""
        return goal_pose9(self.goal_position, self.goal_rotation)

    @property
    def moving(self) -> bool:
        return self.human_motion is not None or self.goal_motion is not None

    @property
    def end_time(self) -> float:
        """The last keyframe's time (s; 0 for a static scene)."""
        ends = [m.end for m in (self.human_motion, self.goal_motion) if m is not None]
        return max(ends, default=0.0)

    def at(self, t: float) -> Scene:
        """The static scene at time ``t`` (s): capsules and goal interpolated, no motion
        (a static scene is its own ``at(t)``)."""
        caps = self.capsules if self.human_motion is None else self.human_motion.at(t)
        if self.goal_motion is None:
            pos, rot = self.goal_position, self.goal_rotation
        else:
            pos, rot = self.goal_motion.at(t)
        return Scene(self.scene_id, self.q_start, pos, rot, caps, list(self.capsule_names))

    def grown(self, margin: float) -> Scene:
        """The scene with every capsule's radius grown by ``margin`` (m), along its motion
        too (a planning margin; the scene itself is unchanged)."""
        caps = self.capsules.copy()
        caps[:, 6] += margin
        motion = self.human_motion
        if motion is not None:
            moved = motion.capsules.copy()
            moved[:, :, 6] += margin
            motion = HumanMotion(motion.t.copy(), moved, tuple(motion.names))
        return dataclasses.replace(self, capsules=caps, human_motion=motion)


def goal_pose9(position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """``[..., 3]`` and ``[..., 3, 3]`` -> ``[..., 9]``: x_g, first column, second column."""
    rotation = np.asarray(rotation)
    return np.concatenate(
        [np.asarray(position), rotation[..., :, 0], rotation[..., :, 1]], axis=-1
    )


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def human_capsules(
    cfg: SceneConfig, rng: np.random.Generator
) -> tuple[np.ndarray, list[str], np.ndarray, dict[str, Any]]:
    """Sample a human: capsules ``[3, 7]`` (torso, upper arm, forearm), names, the hand
    position [3], and the sampled parameters (for provenance)."""
    dist = rng.uniform(*cfg.torso_distance)
    az = math.radians(rng.uniform(*cfg.torso_azimuth_deg))
    h0 = rng.uniform(*cfg.torso_bottom_height)
    length = rng.uniform(*cfg.torso_length)
    side_sign = 1.0 if rng.random() < 0.5 else -1.0  # left or right arm
    arm_type = int(rng.integers(len(cfg.arm_types)))
    torso = HumanTorso(dist, az, h0, length, side_sign, arm_type)
    flex = math.radians(rng.uniform(*cfg.shoulder_flexion_deg))
    abd = math.radians(rng.uniform(*cfg.shoulder_abduction_deg))
    elbow = math.radians(rng.uniform(*cfg.elbow_flexion_deg))
    caps, hand = human_pose(cfg, torso, flex, abd, elbow)
    params = {
        "torso_distance": dist,
        "torso_azimuth_deg": math.degrees(az),
        "torso_bottom_height": h0,
        "torso_length": length,
        "arm_side": "left" if side_sign > 0 else "right",
        "arm_type": arm_type,
        "shoulder_flexion_deg": math.degrees(flex),
        "shoulder_abduction_deg": math.degrees(abd),
        "elbow_flexion_deg": math.degrees(elbow),
    }
    return caps, ["torso", "upper_arm", "forearm"], hand, params


@dataclasses.dataclass(frozen=True)
class HumanTorso:
    """Where a human stands and which arm reaches: torso bottom at ``distance`` (m) and
    ``azimuth`` (rad) from the base, ``bottom_height`` and ``length`` (m), ``side_sign``
    +1 left / -1 right arm, ``arm_type`` an index into ``scene.arm_types``."""

    distance: float
    azimuth: float
    bottom_height: float
    length: float
    side_sign: float
    arm_type: int


def human_pose(
    cfg: SceneConfig, torso: HumanTorso, flex: float, abd: float, elbow: float
) -> tuple[np.ndarray, np.ndarray]:
    """Capsules ``[3, 7]`` (torso, upper arm, forearm) and the hand position [3] (m) of a
    human with arm angles ``flex``, ``abd`` (shoulder flexion, abduction) and ``elbow``
    (flexion), rad."""
    az = torso.azimuth
    d = torso.distance
    bottom = np.array([d * math.cos(az), d * math.sin(az), torso.bottom_height])
    top = bottom + np.array([0.0, 0.0, torso.length])
    forward = -np.array([math.cos(az), math.sin(az), 0.0])  # the human faces the robot
    up = np.array([0.0, 0.0, 1.0])
    left = np.cross(up, forward)
    side = torso.side_sign * left
    l_upper, l_fore = cfg.arm_types[torso.arm_type]
    shoulder = top + cfg.shoulder_offset_side * side - cfg.shoulder_offset_down * up

    # upper arm: from hanging down, swung forward by the flexion, then abducted sideways
    sag = -math.cos(flex) * up + math.sin(flex) * forward
    elbow_pt = shoulder + l_upper * _unit(math.cos(abd) * sag + math.sin(abd) * side)
    # forearm: flexed further (flexion + elbow angle from hanging down), pointing toward the
    # robot: its horizontal part aims at the robot's base axis
    toward = _unit(-np.array([elbow_pt[0], elbow_pt[1], 0.0]))
    pitch = flex + elbow
    hand = elbow_pt + l_fore * (-math.cos(pitch) * up + math.sin(pitch) * toward)
    caps = np.array(
        [
            [*bottom, *top, cfg.torso_radius],
            [*shoulder, *elbow_pt, cfg.upper_arm_radius],
            [*elbow_pt, *hand, cfg.forearm_radius],
        ]
    )
    return caps, hand


def goal_near_hand(
    cfg: SceneConfig, hand: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Goal ``goal_offset`` from the hand toward the robot's base axis (horizontally), EE z
    axis pointing at the hand, random roll about it (:func:`goal_at_hand`)."""
    return goal_at_hand(cfg, hand, rng.uniform(-math.pi, math.pi))


def goal_at_hand(cfg: SceneConfig, hand: np.ndarray, roll: float) -> tuple[np.ndarray, np.ndarray]:
    """The goal pose of a hand at ``hand [3]`` (m) with roll ``roll`` (rad) about the EE z
    axis: position [3], rotation [3, 3]."""
    toward_base = -np.array([hand[0], hand[1], 0.0])
    toward_base = _unit(toward_base)
    pos = hand + cfg.goal_offset * toward_base
    z = _unit(hand - pos)
    ref = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x0 = _unit(np.cross(ref, z))
    y0 = np.cross(z, x0)
    x = math.cos(roll) * x0 + math.sin(roll) * y0
    y = np.cross(z, x)
    return pos, np.stack([x, y, z], axis=1)


def extra_capsules(cfg: SceneConfig, rng: np.random.Generator) -> np.ndarray:
    """``scene.extra_obstacles`` random capsules ``[E, 7]`` around the robot."""
    out = []
    for _ in range(cfg.extra_obstacles):
        d = rng.uniform(*cfg.extra_distance)
        az = rng.uniform(-math.pi, math.pi)
        centre = np.array([d * math.cos(az), d * math.sin(az), rng.uniform(*cfg.extra_height)])
        axis = _unit(rng.normal(size=3))
        half = 0.5 * rng.uniform(*cfg.extra_length)
        out.append(
            [*(centre - half * axis), *(centre + half * axis), rng.uniform(*cfg.extra_radius)]
        )
    return np.asarray(out, dtype=float).reshape(-1, 7)


def sample_human(cfg: SceneConfig, rng: np.random.Generator) -> dict[str, Any]:
    """Sample obstacles and goal of one scene (no start, no IK):
    ``{"capsules", "capsule_names", "goal_position", "goal_rotation", "params"}``."""
    caps, names, hand, params = human_capsules(cfg, rng)
    pos, rot = goal_near_hand(cfg, hand, rng)
    extra = extra_capsules(cfg, rng)
    if len(extra):
        caps = np.concatenate([caps, extra])
        names = names + [f"extra_{i}" for i in range(len(extra))]
    return {
        "capsules": caps,
        "capsule_names": names,
        "goal_position": pos,
        "goal_rotation": rot,
        "params": params,
    }


# ---- JSON ---------------------------------------------------------------------------------
def _array(d: Mapping[str, Any], key: str, shape: tuple[int, ...], where: str) -> np.ndarray:
    if key not in d:
        raise SceneError(f"{where}: missing key '{key}'")
    try:
        a = np.asarray(d[key], dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise SceneError(f"{where}: '{key}' must be numbers of shape {list(shape)}") from exc
    if a.shape != shape:
        raise SceneError(f"{where}: '{key}' must have shape {list(shape)}, got {list(a.shape)}")
    if not np.all(np.isfinite(a)):
        raise SceneError(f"{where}: '{key}' contains NaN or infinity")
    return a


def scene_from_dict(d: Mapping[str, Any], where: str = "scene") -> Scene:
    """Validate and convert a scene JSON object (see module doc)."""
    if not isinstance(d, Mapping):
        raise SceneError(f"{where}: expected a JSON object, got {type(d).__name__}")
    sid = d.get("scene_id")
    if not isinstance(sid, str) or not sid:
        raise SceneError(f"{where}: 'scene_id' must be a non-empty string")
    where = f"{where} '{sid}'"
    q = _array(d, "q_start", (DOF,), where)  # the joint limits: the planner's start check
    human = _human_motion(d["human_motion"], where) if "human_motion" in d else None
    goal = _goal_motion(d["goal_motion"], where) if "goal_motion" in d else None
    if "human_keypoints" in d:  # the human as a body tracker sees it (data/keypoints.py)
        if "capsules" in d or "human_motion" in d:
            raise SceneError(
                f"{where}: give the human once: 'human_keypoints', or 'capsules' / 'human_motion'"
            )
        try:
            t, frames, names = parse_keypoints(d["human_keypoints"], where)
        except KeypointError as exc:
            raise SceneError(str(exc)) from None
        if t is None:
            caps = frames[0]
        else:
            t = _times({"t": t.tolist()}, f"{where}: human_keypoints")
            human = HumanMotion(t, frames, tuple(names))
            caps = human.at(0.0)
    elif human is not None and "capsules" not in d:
        caps, names = human.at(0.0), list(human.names)
    else:
        caps, names = _capsule_list(d.get("capsules"), f"{where}: capsules", "capsules")
    if human is not None and (
        names != list(human.names) or np.abs(caps - human.at(0.0)).max(initial=0.0) > 1e-6
    ):
        raise SceneError(
            f"{where}: 'capsules' must equal 'human_motion' at t = 0 (same names, ends and "
            "radii), or be omitted"
        )
    if goal is not None and "goal_position" not in d and "goal_rotation" not in d:
        pos, rot = goal.at(0.0)
    else:
        pos = _array(d, "goal_position", (3,), where)
        rot = _rotation(_array(d, "goal_rotation", (3, 3), where), where, "goal_rotation")
        if goal is not None:
            p0, r0 = goal.at(0.0)
            if np.abs(pos - p0).max() > 1e-6 or np.abs(rot - r0).max() > 1e-6:
                raise SceneError(
                    f"{where}: 'goal_position' / 'goal_rotation' must equal 'goal_motion' at "
                    "t = 0, or be omitted"
                )
    return Scene(
        scene_id=sid,
        q_start=q,
        goal_position=pos,
        goal_rotation=rot,
        capsules=np.asarray(caps, dtype=float).reshape(-1, 7),
        capsule_names=names,
        human_motion=human,
        goal_motion=goal,
    )


def _rotation(rot: np.ndarray, where: str, key: str) -> np.ndarray:
    if np.abs(rot.T @ rot - np.eye(3)).max() > 1e-6 or np.linalg.det(rot) < 0:
        raise SceneError(
            f"{where}: '{key}' must be a proper rotation matrix (R^T R = I, det = +1)"
        )
    return rot


def _capsule_list(caps_in: Any, cw0: str, key: str) -> tuple[np.ndarray, list[str]]:
    """``[n, 7]`` capsules and their names from a list of ``{name, p1, p2, radius}``."""
    if not isinstance(caps_in, list):
        raise SceneError(f"{cw0.rsplit(':', 1)[0]}: '{key}' must be a list of "
                         "{name, p1, p2, radius}")  # fmt: skip
    caps, names = [], []
    for i, c in enumerate(caps_in):
        cw = f"{cw0}[{i}]"
        if not isinstance(c, Mapping):
            raise SceneError(f"{cw} must be an object with name, p1, p2, radius")
        name = c.get("name", f"capsule_{i}")
        if not isinstance(name, str):
            raise SceneError(f"{cw}: 'name' must be a string")
        p1 = _array(c, "p1", (3,), cw)
        p2 = _array(c, "p2", (3,), cw)
        r = c.get("radius")
        try:
            rf = float(r) if isinstance(r, int | float) and not isinstance(r, bool) else math.nan
        except OverflowError:  # an integer beyond float range
            rf = math.inf
        if not math.isfinite(rf) or rf <= 0:
            raise SceneError(f"{cw}: 'radius' must be a finite number > 0 (m), got {r!r}")
        caps.append([*p1, *p2, rf])
        names.append(name)
    return np.asarray(caps, dtype=float).reshape(-1, 7), names


def _times(d: Mapping[str, Any], where: str) -> np.ndarray:
    t = d.get("t")
    if not isinstance(t, list) or not t:
        raise SceneError(f"{where}: 't' must be a non-empty list of times (s)")
    ts = _array(d, "t", (len(t),), where)
    if np.any(np.diff(ts) <= 0):
        raise SceneError(f"{where}: 't' must be strictly increasing, got {ts.tolist()}")
    return ts


def _human_motion(d: Any, where: str) -> HumanMotion:
    w = f"{where}: human_motion"
    if not isinstance(d, Mapping):
        raise SceneError(f"{w} must be an object with 't' and 'capsules'")
    t = _times(d, w)
    frames = d.get("capsules")
    if not isinstance(frames, list) or len(frames) != len(t):
        raise SceneError(
            f"{w}: 'capsules' must be a list of {len(t)} keyframes (one per time in 't')"
        )
    caps, names = [], None
    for i, f in enumerate(frames):
        c, n = _capsule_list(f, f"{w}.capsules[{i}]", f"capsules[{i}]")
        if names is None:
            names = n
        elif n != names:
            raise SceneError(
                f"{w}.capsules[{i}]: capsules {n} differ from keyframe 0's {names}; every "
                "keyframe must list the same capsules (names, count, order)"
            )
        caps.append(c)
    return HumanMotion(t, np.stack(caps), tuple(names or ()))


def _goal_motion(d: Any, where: str) -> GoalMotion:
    w = f"{where}: goal_motion"
    if not isinstance(d, Mapping):
        raise SceneError(f"{w} must be an object with 't', 'position' and 'rotation'")
    t = _times(d, w)
    pos = _array(d, "position", (len(t), 3), w)
    rot = _array(d, "rotation", (len(t), 3, 3), w)
    for i in range(len(t)):
        _rotation(rot[i], w, f"rotation[{i}]")
    return GoalMotion(t, pos, rot)


def scene_to_dict(scene: Scene) -> dict[str, Any]:
    """The scene as a JSON-ready dict (inverse of :func:`scene_from_dict`)."""
    out: dict[str, Any] = {
        "scene_id": scene.scene_id,
        "q_start": scene.q_start.tolist(),
        "goal_position": scene.goal_position.tolist(),
        "goal_rotation": scene.goal_rotation.tolist(),
        "capsules": [
            {"name": n, "p1": c[:3].tolist(), "p2": c[3:6].tolist(), "radius": float(c[6])}
            for n, c in zip(scene.capsule_names, scene.capsules)
        ],
    }
    if scene.human_motion is not None:
        hm = scene.human_motion
        out["human_motion"] = {
            "t": hm.t.tolist(),
            "capsules": [
                [
                    {"name": n, "p1": c[:3].tolist(), "p2": c[3:6].tolist(), "radius": float(c[6])}
                    for n, c in zip(hm.names, frame)
                ]
                for frame in hm.capsules
            ],
        }
    if scene.goal_motion is not None:
        gm = scene.goal_motion
        out["goal_motion"] = {
            "t": gm.t.tolist(),
            "position": gm.position.tolist(),
            "rotation": gm.rotation.tolist(),
        }
    return out


def load_scenes(path: str | Path) -> list[Scene | SceneError]:
    """Scenes from a JSON file (one object or a list) or a JSONL file (one per line).

    Each entry is a :class:`Scene` or the :class:`SceneError` that rejected it, so callers
    can report every bad scene and still handle the others.
    """
    path = Path(path)
    text = path.read_text()
    if not text.strip():
        raise SceneError(f"{path}: file is empty; expected a scene JSON object or JSONL lines")
    items: list[tuple[str, Any]] = []
    try:
        obj = json.loads(text)
        objs = obj if isinstance(obj, list) else [obj]
        items = [(f"{path}[{i}]", o) for i, o in enumerate(objs)]
    except json.JSONDecodeError:
        for n, line in enumerate(text.splitlines(), 1):
            if not line.strip():
                continue
            try:
                items.append((f"{path}:{n}", json.loads(line)))
            except json.JSONDecodeError as exc:
                items.append((f"{path}:{n}", SceneError(f"{path}:{n}: invalid JSON ({exc.msg})")))
    out: list[Scene | SceneError] = []
    for where, o in items:
        if isinstance(o, SceneError):
            out.append(o)
            continue
        try:
            out.append(scene_from_dict(o, where))
        except SceneError as exc:
            out.append(exc)
    return out
