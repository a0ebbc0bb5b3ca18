"""The human as a body tracker sees it: keypoints in, capsules out.

A scene may give its human as ``"human_keypoints"`` instead of ``"capsules"``::

    "human_keypoints": {
      "frame": "base" | "camera",          # camera: "extrinsic" maps camera -> robot base
      "extrinsic": [[4 floats] x 4],        # a rigid transform (R^T R = I, det +1, 0 0 0 1)
      "points": {"neck": [x, y, z], "pelvis": [...], "left_shoulder": [...], ...},
      "sigma": {"left_wrist": 0.02, ...},   # optional: per-keypoint position std (m)
      "radii": {"torso": 0.15, "upper_arm": 0.05, "forearm": 0.045}   # optional
    }

or, for a moving human, ``"t": [times]`` with ``"points"`` a list of such mappings, one
per time (keyframes, as ``human_motion``). The keypoint names are the COCO / body-tracker
ones (:data:`KEYPOINTS`: ``neck``, ``pelvis``, ``left_/right_shoulder``, ``_elbow``,
``_wrist``), metres. The fit: the torso from the pelvis to the neck, each upper arm from its
shoulder to its elbow, each forearm from its elbow to its wrist (:data:`CAPSULES`); radii
from ``"radii"``, else hatraj's ``scene:`` section (``torso_radius``, ``upper_arm_radius``,
``forearm_radius``), each grown by its capsule's uncertainty (the larger ``sigma`` of its two
keypoints: the ``Z_d`` of the separation rule).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = [
    "CAPSULES",
    "KEYPOINTS",
    "KeypointError",
    "capsules_to_keypoints",
    "keypoints_to_capsules",
    "parse_keypoints",
    "rigid_transform",
]

KEYPOINTS = (
    "neck",
    "pelvis",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
)
# (capsule name, first keypoint, second keypoint, radius key)
CAPSULES = (
    ("torso", "pelvis", "neck", "torso"),
    ("left_upper_arm", "left_shoulder", "left_elbow", "upper_arm"),
    ("left_forearm", "left_elbow", "left_wrist", "forearm"),
    ("right_upper_arm", "right_shoulder", "right_elbow", "upper_arm"),
    ("right_forearm", "right_elbow", "right_wrist", "forearm"),
)


class KeypointError(ValueError):
    """Keypoints or their transform are malformed; the message names the field (a scene's
    loader reports it as a :class:`~hatraj.data.scene.SceneError`)."""


def _error(msg: str) -> Exception:
    return KeypointError(msg)


def rigid_transform(m: Any, where: str) -> np.ndarray:
    """A ``4 x 4`` rigid transform, checked (rotation proper, last row ``0 0 0 1``)."""
    try:
        T = np.asarray(m, dtype=float)
    except (TypeError, ValueError):
        raise _error(f"{where}: must be a 4 x 4 matrix of numbers") from None
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise _error(f"{where}: must be a finite 4 x 4 matrix, got shape {T.shape}")
    R = T[:3, :3]
    if (
        np.abs(R.T @ R - np.eye(3)).max() > 1e-6
        or np.linalg.det(R) < 0
        or np.abs(T[3] - [0, 0, 0, 1]).max() > 1e-9
    ):
        raise _error(
            f"{where}: must be rigid (rotation with R^T R = I and det +1, last row 0 0 0 1)"
        )
    return T


def default_radii() -> dict[str, float]:
    """Capsule radii from hatraj's packaged ``scene:`` section."""
    from hatraj.core.sources import default_params

    s = default_params()["scene"]
    return {
        "torso": float(s["torso_radius"]),
        "upper_arm": float(s["upper_arm_radius"]),
        "forearm": float(s["forearm_radius"]),
    }


def keypoints_to_capsules(
    points: Any,
    radii: Mapping[str, float] | None = None,
    extrinsic: np.ndarray | None = None,
    sigma: Mapping[str, float] | None = None,
    where: str = "human_keypoints",
) -> tuple[np.ndarray, list[str]]:
    """Capsules ``[5, 7]`` (``[p1, p2, radius]``, m, robot base frame) and their names
    (:data:`CAPSULES`) fitted to ``points`` (``{keypoint: [x, y, z]}``, m, in the frame that
    ``extrinsic`` maps to the base; None: already the base). A missing or non-finite
    keypoint, or a bad radius or sigma, is a :class:`KeypointError` naming it."""
    if not isinstance(points, Mapping):
        raise _error(f"{where}.points: must be an object of keypoint name -> [x, y, z]")
    unknown = sorted(set(points) - set(KEYPOINTS))
    if unknown:
        raise _error(
            f"{where}.points: unknown keypoint(s) {', '.join(unknown)}; known: "
            f"{', '.join(KEYPOINTS)}"
        )
    xyz = {}
    for name in KEYPOINTS:
        if name not in points:
            raise _error(f"{where}.points: missing '{name}' (needed: {', '.join(KEYPOINTS)})")
        try:
            p = np.asarray(points[name], dtype=float)
        except (TypeError, ValueError):
            raise _error(f"{where}.points.{name}: must be [x, y, z] numbers") from None
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise _error(f"{where}.points.{name}: must be 3 finite numbers (m), got {p.tolist()}")
        if extrinsic is not None:
            p = extrinsic[:3, :3] @ p + extrinsic[:3, 3]
        xyz[name] = p
    r = dict(default_radii() if radii is None else {**default_radii(), **radii})
    for k, v in r.items():
        if not isinstance(v, int | float) or isinstance(v, bool) or not v > 0:
            raise _error(f"{where}.radii.{k}: must be a number > 0 (m), got {v!r}")
    sig = dict(sigma or {})
    for k, v in sig.items():
        if k not in KEYPOINTS:
            raise _error(f"{where}.sigma: unknown keypoint '{k}'")
        if not isinstance(v, int | float) or isinstance(v, bool) or not v >= 0:
            raise _error(f"{where}.sigma.{k}: must be a number >= 0 (m), got {v!r}")
    caps = np.array(
        [
            [*xyz[a], *xyz[b], r[rk] + max(sig.get(a, 0.0), sig.get(b, 0.0))]
            for _, a, b, rk in CAPSULES
        ]
    )
    return caps, [c[0] for c in CAPSULES]


def capsules_to_keypoints(caps: np.ndarray, names: list[str]) -> dict[str, list[float]]:
    """The keypoints of capsules named as :data:`CAPSULES` (the inverse of the fit; e.g.
    what a tracker would report of a simulated human), ``{keypoint: [x, y, z]}``."""
    index = {n: i for i, n in enumerate(names)}
    out: dict[str, list[float]] = {}
    for cname, a, b, _ in CAPSULES:
        if cname in index:
            c = caps[index[cname]]
            out.setdefault(a, c[:3].tolist())
            out.setdefault(b, c[3:6].tolist())
    return out


def parse_keypoints(d: Any, where: str) -> tuple[np.ndarray | None, np.ndarray, list[str]]:
    """A scene's ``human_keypoints`` object: ``(t [k] or None, capsules [k, 5, 7],
    names)`` (module doc)."""
    w = f"{where}: human_keypoints"
    if not isinstance(d, Mapping):
        raise _error(f"{w} must be an object with 'points' (and 'frame', 'extrinsic')")
    known = {"frame", "extrinsic", "points", "sigma", "radii", "t"}
    unknown = sorted(set(d) - known)
    if unknown:
        raise _error(
            f"{w}: unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}"
        )
    frame = d.get("frame", "base")
    if frame not in ("base", "camera"):
        raise _error(f"{w}.frame: must be 'base' or 'camera', got {frame!r}")
    T = None
    if frame == "camera":
        if "extrinsic" not in d:
            raise _error(f"{w}.extrinsic: a camera-frame scene needs the camera -> base 4 x 4")
        T = rigid_transform(d["extrinsic"], f"{w}.extrinsic")
    elif "extrinsic" in d:
        raise _error(f'{w}.extrinsic: given with frame \'base\'; set "frame": "camera"')
    radii, sigma = d.get("radii"), d.get("sigma")
    if radii is not None and not isinstance(radii, Mapping):
        raise _error(f"{w}.radii: must be an object (torso, upper_arm, forearm)")
    if sigma is not None and not isinstance(sigma, Mapping):
        raise _error(f"{w}.sigma: must be an object of keypoint name -> std (m)")
    if "t" not in d:
        caps, names = keypoints_to_capsules(d.get("points"), radii, T, sigma, w)
        return None, caps[None], names
    t = d["t"]
    frames = d.get("points")
    if not isinstance(t, list) or not isinstance(frames, list) or len(frames) != len(t):
        raise _error(f"{w}: with 't', 'points' must be a list of one mapping per time")
    caps = [
        keypoints_to_capsules(f, radii, T, sigma, f"{w}[{i}]")[0] for i, f in enumerate(frames)
    ]
    return np.asarray(t, dtype=float), np.stack(caps), [c[0] for c in CAPSULES]
