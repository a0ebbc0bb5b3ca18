"""Moving scenes: a human reaching from a rest posture to the dataset's handover posture.

The torso stays where :func:`hatraj.data.scene.human_capsules` put it; the arm starts in a
rest posture (``moving.rest_*`` angles) and its hand travels the straight line to the
handover posture's hand with minimum-jerk timing ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5``
(human reaching follows minimum jerk, Flash & Hogan 1985), lasting ``1.875 L / v_peak`` for
a path of length ``L`` and a peak hand speed ``v_peak`` drawn from ``moving.peak_hand_speed``.
At each keyframe the three arm angles that put the hand on the line are solved (least
squares from the previous keyframe's, within the rest-to-handover range); the goal rides on
the hand (:func:`hatraj.data.scene.goal_at_hand`, one roll per scene). The start is valid
against the human at every keyframe (a robot that stays still is never touched), and with
``ik_cfg`` the final goal has a valid IK solution (as the dataset keeps).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares

from hatraj.core.config import IKConfig, MovingConfig, SceneConfig
from hatraj.data.human_motion import GoalMotion, HumanMotion
from hatraj.data.scene import (
    HumanTorso,
    Scene,
    extra_capsules,
    goal_at_hand,
    human_capsules,
    human_pose,
)
from hatraj.robot.collision import CollisionModel
from hatraj.robot.ik import solve_ik

__all__ = ["draw_moving_scene", "draw_moving_scenes", "minimum_jerk"]

_NAMES = ["torso", "upper_arm", "forearm"]


def minimum_jerk(tau: np.ndarray) -> np.ndarray:
    """The minimum-jerk profile ``s(tau)`` (0 -> 1, zero velocity and acceleration at both
    ends) at ``tau`` in [0, 1]."""
    tau = np.clip(np.asarray(tau, float), 0.0, 1.0)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


def draw_person(
    cfg: SceneConfig, mcfg: MovingConfig, rng: np.random.Generator
) -> tuple[HumanTorso, np.ndarray, np.ndarray, np.ndarray]:
    """A person of ``scene:`` as a moving scene draws one: ``(torso, rest [3], handover
    [3], hand [3])``: the arm's rest and handover angles (rad: shoulder flexion, abduction,
    elbow flexion) and the handover hand (m)."""
    _, _, hand_h, p = human_capsules(cfg, rng)
    torso = HumanTorso(
        p["torso_distance"],
        math.radians(p["torso_azimuth_deg"]),
        p["torso_bottom_height"],
        p["torso_length"],
        1.0 if p["arm_side"] == "left" else -1.0,
        p["arm_type"],
    )
    handover = np.radians(
        [p["shoulder_flexion_deg"], p["shoulder_abduction_deg"], p["elbow_flexion_deg"]]
    )
    rest = np.radians(
        [
            rng.uniform(*mcfg.rest_shoulder_flexion_deg),
            rng.uniform(*mcfg.rest_shoulder_abduction_deg),
            rng.uniform(*mcfg.rest_elbow_flexion_deg),
        ]
    )
    return torso, rest, handover, hand_h


def _reach(
    cfg: SceneConfig,
    mcfg: MovingConfig,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """One reach: keyframe times ``[k]`` (s), human capsules ``[k, 3, 7]`` and hands
    ``[k, 3]``; None when the arm cannot keep the hand on the straight line."""
    torso, rest, handover, hand_h = draw_person(cfg, mcfg, rng)
    _, hand_r = human_pose(cfg, torso, *rest)
    length = float(np.linalg.norm(hand_h - hand_r))
    duration = 1.875 * length / rng.uniform(*mcfg.peak_hand_speed)
    onset = rng.uniform(*mcfg.onset_s)
    s = minimum_jerk(np.linspace(0.0, 1.0, mcfg.keyframes))
    # the angles stay within the rest and handover ranges of moving: and scene:
    lo = np.radians(
        [
            min(mcfg.rest_shoulder_flexion_deg[0], cfg.shoulder_flexion_deg[0]),
            min(mcfg.rest_shoulder_abduction_deg[0], cfg.shoulder_abduction_deg[0]),
            min(mcfg.rest_elbow_flexion_deg[0], cfg.elbow_flexion_deg[0]),
        ]
    )
    hi = np.radians(
        [
            max(mcfg.rest_shoulder_flexion_deg[1], cfg.shoulder_flexion_deg[1]),
            max(mcfg.rest_shoulder_abduction_deg[1], cfg.shoulder_abduction_deg[1]),
            max(mcfg.rest_elbow_flexion_deg[1], cfg.elbow_flexion_deg[1]),
        ]
    )
    angles = [rest]
    for sk in s[1:-1]:
        target = hand_r + sk * (hand_h - hand_r)

        def miss(a: np.ndarray, target=target) -> np.ndarray:
            return human_pose(cfg, torso, *a)[1] - target

        x0 = np.clip(rest + sk * (handover - rest), lo, hi)
        fit = least_squares(miss, x0, bounds=(lo, hi), xtol=1e-12, ftol=1e-12)
        if float(np.linalg.norm(fit.fun)) > mcfg.arm_fit_tol:
            return None
        angles.append(fit.x)
    angles.append(handover)
    poses = [human_pose(cfg, torso, *a) for a in angles]
    t = onset + duration * np.linspace(0.0, 1.0, mcfg.keyframes)
    caps = np.stack([c for c, _ in poses])
    hands = np.stack([h for _, h in poses])
    if onset > 0.0:  # at rest from t = 0 until the reach starts
        t = np.concatenate([[0.0], t])
        caps = np.concatenate([caps[:1], caps])
        hands = np.concatenate([hands[:1], hands])
    return t, caps, hands


def draw_moving_scene(
    collision: CollisionModel,
    cfg: SceneConfig,
    mcfg: MovingConfig,
    rng: np.random.Generator,
    scene_id: str,
    ik_cfg: IKConfig | None = None,
) -> tuple[Scene | None, str]:
    """A moving scene (module doc) and ``""``, or ``(None, reason)`` after
    ``moving.max_tries`` draws (the reason of the last one)."""
    why = ""
    for _ in range(mcfg.max_tries):
        reach = _reach(cfg, mcfg, rng)
        if reach is None:
            why = "arm_off_path"
            continue
        t, caps, hands = reach
        roll = rng.uniform(-math.pi, math.pi)
        goals = [goal_at_hand(cfg, h, roll) for h in hands]
        extra = extra_capsules(cfg, rng)
        names = _NAMES + [f"extra_{i}" for i in range(len(extra))]
        if len(extra):
            caps = np.concatenate([caps, np.broadcast_to(extra, (len(t), *extra.shape))], 1)
        union = caps.reshape(-1, 7)  # valid against every keyframe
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
        if ik_cfg is not None:
            ik = solve_ik(collision, pos[-1], rot[-1], ik_cfg, rng, caps[-1])
            if not ik.success:
                why = f"ik_{ik.reason}"
                continue
        human = HumanMotion(t, caps, tuple(names))
        goal = GoalMotion(t.copy(), pos, rot)
        scene = Scene(scene_id, q, pos[0], rot[0], caps[0].copy(), list(names), human, goal)
        return scene, ""
    return None, why


def draw_moving_scenes(
    collision: CollisionModel,
    cfg: SceneConfig,
    mcfg: MovingConfig,
    n: int,
    seed: int,
    prefix: str = "moving",
    ik_cfg: IKConfig | None = None,
) -> list[Scene]:
    """``n`` moving scenes, scene ``i`` from ``SeedSequence([seed, i])`` (a ``ValueError``
    names the reason when one cannot be drawn)."""
    out = []
    for i in range(n):
        rng = np.random.default_rng(np.random.SeedSequence([seed, i]))
        scene, why = draw_moving_scene(
            collision, cfg, mcfg, rng, f"{prefix}-{seed}-{i:05d}", ik_cfg
        )
        if scene is None:
            raise ValueError(
                f"moving scene {i} of seed {seed}: no draw kept in moving.max_tries = "
                f"{mcfg.max_tries} ({why}); widen moving.* or scene.* ranges"
            )
        out.append(scene)
    return out
