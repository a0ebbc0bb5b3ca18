"""Human motions beyond our own reach generator: benchmark families for the closed loop.

:mod:`hatraj.data.moving` draws one kind of motion, the very model the anticipation fits:
the hand on a straight minimum-jerk path from rest to the handover posture. A person does
more. Each family here draws the same person (:func:`hatraj.data.scene.human_capsules`:
torso, arm type, handover posture) and the same rest posture as ``moving:``, and moves
the arm's joints instead of the hand (``motions:`` settings):

- ``curved``: the three arm angles turn from rest to the handover posture with minimum-jerk
  timing (segment rotations: the hand moves on a curve, not a line);
- ``retarget``: a reach toward a posture whose hand is ``offset_m`` off, redirected
  to the handover posture at ``retarget_phase`` of it (the superposition of two
  minimum-jerk submovements, Flash & Henis 1991);
- ``correct``: that first reach ends off, holds ``hold_s``, then corrects;
- ``sway``: after a curved reach the held-out hand sways ``sway_m`` at
  ``sway_hz`` for ``sway_s`` (two axes, a quarter period apart);
- ``step``: the person steps ``step_m`` toward the robot during a curved reach
  (starting at ``step_phase`` of it);
- ``withdraw``: a curved reach, a hold of ``hold_s``, then the arm back to rest
  before the robot can arrive (the goal rides the hand back: the robot must not chase it
  into the body);
- ``twice``: a reach to another handover posture, a hold, back to rest, then the reach to
  the handover posture.

The arm's angles are keyframed at ``motions.keyframe_hz``; the goal rides on the hand
(:func:`hatraj.data.scene.goal_at_hand`, one roll per scene). As in ``moving``, the start is
valid against the human at every keyframe (a robot that stays still is never touched) and,
with ``ik_cfg``, the final goal has a valid IK solution (except ``withdraw``, whose goal
ends at the resting hand).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from hatraj.core.config import IKConfig, MotionsConfig, MovingConfig, SceneConfig
from hatraj.data.human_motion import GoalMotion, HumanMotion
from hatraj.data.moving import draw_moving_scene, draw_person, minimum_jerk
from hatraj.data.scene import (
    HumanTorso,
    Scene,
    extra_capsules,
    goal_at_hand,
    human_pose,
)
from hatraj.robot.collision import CollisionModel
from hatraj.robot.ik import solve_ik

__all__ = ["MOTION_FAMILIES", "draw_motion_scene", "draw_motion_scenes"]

MOTION_FAMILIES = (
    "straight", "curved", "retarget", "correct", "sway", "step", "withdraw", "twice",
)  # fmt: skip
_NAMES = ["torso", "upper_arm", "forearm"]


@dataclasses.dataclass(frozen=True)
class _Person:
    torso: HumanTorso
    rest: np.ndarray  # [3] rad: shoulder flexion, abduction, elbow flexion
    handover: np.ndarray  # [3] rad


def _u(rng: np.random.Generator, lim: tuple[float, float]) -> float:
    return float(rng.uniform(*lim))


def _person(cfg: SceneConfig, mcfg: MovingConfig, rng: np.random.Generator) -> _Person:
    torso, rest, handover, _ = draw_person(cfg, mcfg, rng)
    return _Person(torso, rest, handover)


def _hand(cfg: SceneConfig, torso: HumanTorso, a: np.ndarray) -> np.ndarray:
    return human_pose(cfg, torso, *a)[1]


def _duration(cfg, mcfg, person: _Person, a0, a1, rng) -> float:
    """Minimum-jerk duration of the arm move ``a0 -> a1``: ``1.875 L / v_peak`` for the hand
    chord ``L`` (at least 0.2 s)."""
    chord = float(np.linalg.norm(_hand(cfg, person.torso, a1) - _hand(cfg, person.torso, a0)))
    return max(1.875 * chord / _u(rng, mcfg.peak_hand_speed), 0.2)


def _sub(t: np.ndarray, t0: float, dur: float) -> np.ndarray:
    """A minimum-jerk submovement's progress ``[len(t)]`` (0 before ``t0``, 1 after)."""
    return minimum_jerk((t - t0) / dur)


def _offset_posture(cfg, person: _Person, dist: float, rng) -> np.ndarray:
    """A posture near the handover whose hand is ``dist`` (m) from the handover hand."""
    hand0 = _hand(cfg, person.torso, person.handover)
    d = rng.normal(size=3)
    d /= np.linalg.norm(d)
    lo, hi = 0.0, 1.5  # rad along d: bisect the hand's distance
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if np.linalg.norm(_hand(cfg, person.torso, person.handover + mid * d) - hand0) < dist:
            lo = mid
        else:
            hi = mid
    return person.handover + lo * d


def _timeline(
    family: str, cfg: SceneConfig, mcfg: MovingConfig, fam: MotionsConfig, person: _Person, rng
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Keyframe times ``[k]`` (s), arm angles ``[k, 3]`` (rad) and the torso's step toward
    the robot ``[k]`` (m) of one ``family`` motion."""
    rest, hand_pose = person.rest, person.handover
    onset = _u(rng, mcfg.onset_s)
    reach = _duration(cfg, mcfg, person, rest, hand_pose, rng)
    shift_end = None
    if family in ("retarget", "correct"):
        first = _offset_posture(cfg, person, _u(rng, fam.offset_m), rng)
        d1 = _duration(cfg, mcfg, person, rest, first, rng)
        if family == "retarget":
            t1 = onset + _u(rng, fam.retarget_phase) * d1
        else:
            t1 = onset + d1 + _u(rng, fam.hold_s)
        d2 = _duration(cfg, mcfg, person, first, hand_pose, rng)
        end = t1 + d2

        def angles(t):
            return (
                rest
                + _sub(t, onset, d1)[:, None] * (first - rest)
                + _sub(t, t1, d2)[:, None] * (hand_pose - first)
            )
    elif family == "twice":
        lo = np.radians([cfg.shoulder_flexion_deg[0], cfg.shoulder_abduction_deg[0],
                         cfg.elbow_flexion_deg[0]])  # fmt: skip
        hi = np.radians([cfg.shoulder_flexion_deg[1], cfg.shoulder_abduction_deg[1],
                         cfg.elbow_flexion_deg[1]])  # fmt: skip
        first = rng.uniform(lo, hi)
        d1 = _duration(cfg, mcfg, person, rest, first, rng)
        t1 = onset + d1 + _u(rng, fam.hold_s)
        d2 = _duration(cfg, mcfg, person, first, rest, rng)
        t2 = t1 + d2 + _u(rng, fam.hold_s)
        end = t2 + reach

        def angles(t):
            return (
                rest
                + (_sub(t, onset, d1) - _sub(t, t1, d2))[:, None] * (first - rest)
                + _sub(t, t2, reach)[:, None] * (hand_pose - rest)
            )
    elif family == "withdraw":
        t1 = onset + reach + _u(rng, fam.hold_s)
        back = _duration(cfg, mcfg, person, hand_pose, rest, rng)
        end = t1 + back

        def angles(t):
            s = _sub(t, onset, reach) - _sub(t, t1, back)
            return rest + s[:, None] * (hand_pose - rest)
    else:  # curved, sway, step: the curved reach
        reach_end = onset + reach
        sway_end = reach_end + (fam.sway_s if family == "sway" else 0.0)
        amp = _u(rng, fam.sway_m) / float(sum(cfg.arm_types[person.torso.arm_type]))
        hz = _u(rng, fam.sway_hz)

        def angles(t):
            a = rest + _sub(t, onset, reach)[:, None] * (hand_pose - rest)
            if family == "sway":  # the held-out hand sways about the handover posture
                ramp = 0.25 / hz  # in and out over a quarter period
                w = np.clip(np.minimum(t - reach_end, sway_end - t) / ramp, 0.0, 1.0)
                ph = 2.0 * math.pi * hz * (t - reach_end)
                a = a + w[:, None] * amp * np.stack(
                    [np.sin(ph), np.sin(ph + 0.5 * math.pi), np.zeros_like(ph)], 1
                )
            return a

        end = sway_end
        if family == "step":
            step_len = _u(rng, fam.step_m)
            t_step = onset + _u(rng, fam.step_phase) * reach
            d_step = _u(rng, fam.step_s)
            shift_end = (step_len, t_step, d_step)
            end = max(end, t_step + d_step)
    n = max(math.ceil(end * fam.keyframe_hz), 1) + 1
    t = np.linspace(0.0, end, n)
    shift = np.zeros(n)
    if shift_end is not None:
        step_len, t_step, d_step = shift_end
        shift = step_len * _sub(t, t_step, d_step)
    return t, angles(t), shift


def draw_motion_scene(
    collision: CollisionModel,
    cfg: SceneConfig,
    mcfg: MovingConfig,
    fam: MotionsConfig,
    family: str,
    rng: np.random.Generator,
    scene_id: str,
    ik_cfg: IKConfig | None = None,
) -> tuple[Scene | None, str]:
    """A ``family`` scene (module doc) and ``""``, or ``(None, reason)`` after
    ``moving.max_tries`` draws. ``straight`` is :func:`hatraj.data.moving.draw_moving_scene`."""
    if family not in MOTION_FAMILIES:
        raise ValueError(f"motion family must be one of {MOTION_FAMILIES}, got {family!r}")
    if family == "straight":
        return draw_moving_scene(collision, cfg, mcfg, rng, scene_id, ik_cfg)
    why = ""
    for _ in range(mcfg.max_tries):
        person = _person(cfg, mcfg, rng)
        t, angles, shift = _timeline(family, cfg, mcfg, fam, person, rng)
        poses = [
            human_pose(
                cfg, dataclasses.replace(person.torso, distance=person.torso.distance - s), *a
            )
            for a, s in zip(angles, shift)
        ]
        caps = np.stack([c for c, _ in poses])
        hands = np.stack([h for _, h in poses])
        if float(hands[:, 2].min()) < 0.0:  # the hand would pass under the table
            why = "hand_below_table"
            continue
        roll = rng.uniform(-math.pi, math.pi)
        goals = [goal_at_hand(cfg, h, roll) for h in hands]
        extra = extra_capsules(cfg, rng)
        names = _NAMES + [f"extra_{i}" for i in range(len(extra))]
        if len(extra):
            caps = np.concatenate([caps, np.broadcast_to(extra, (len(t), *extra.shape))], 1)
        union = caps.reshape(-1, 7)
        q = None
        for _ in range(cfg.max_start_tries):
            cand = rng.uniform(*collision.box(math.radians(cfg.start_range_deg)))
            if collision.is_valid(cand, union):
                q = cand
                break
        if q is None:
            why = "start_invalid"
            continue
        pos = np.stack([g[0] for g in goals])
        rot = np.stack([g[1] for g in goals])
        if ik_cfg is not None and family != "withdraw":
            ik = solve_ik(collision, pos[-1], rot[-1], ik_cfg, rng, caps[-1])
            if not ik.success:
                why = f"ik_{ik.reason}"
                continue
        human = HumanMotion(t, caps, tuple(names))
        goal = GoalMotion(t.copy(), pos, rot)
        return Scene(scene_id, q, pos[0], rot[0], caps[0].copy(), list(names), human, goal), ""
    return None, why


def draw_motion_scenes(
    collision: CollisionModel,
    cfg: SceneConfig,
    mcfg: MovingConfig,
    fam: MotionsConfig,
    family: str,
    n: int,
    seed: int,
    ik_cfg: IKConfig | None = None,
) -> list[Scene]:
    """``n`` scenes of ``family``, scene ``i`` from ``SeedSequence([seed, i])``, named
    ``<family>-<seed>-<i>`` (a ``ValueError`` names the reason when one cannot be drawn)."""
    out = []
    prefix = "moving" if family == "straight" else family  # straight: as draw_moving_scenes
    for i in range(n):
        rng = np.random.default_rng(np.random.SeedSequence([seed, i]))
        scene, why = draw_motion_scene(
            collision, cfg, mcfg, fam, family, rng, f"{prefix}-{seed}-{i:05d}", ik_cfg
        )
        if scene is None:
            raise ValueError(
                f"{family} scene {i} of seed {seed}: no draw kept in moving.max_tries = "
                f"{mcfg.max_tries} ({why}); widen moving.* or scene.* ranges"
            )
        out.append(scene)
    return out
