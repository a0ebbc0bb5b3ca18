"""The UR5 (with F/T sensor and contact plate) through Pinocchio: the project's one adapter.

World frame = the URDF root (robot base on the table top, z = 0). The EE frame is ``tool0``
translated by ``robot.tool_length`` along tool0's z axis. The joint limits are the URDF's
own (``robot.urdf``: ``ur5_robot.urdf`` +-2 pi, the elbow +-pi;
``ur5_joint_limited_robot.urdf`` +-pi on every joint), read here and asked by every stage
through the chain. Pinocchio is the reference: the batched numpy/torch kinematics in
:mod:`hatraj.robot.kinematics` are built from this model's joint placements and tested against it.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin

from hatraj.core.config import ConfigError, RobotConfig

__all__ = ["DOF", "UR5", "KinematicChain", "ur_description_dir"]

DOF = 6
_AXES = {"RX": 0, "RY": 1, "RZ": 2}


def ur_description_dir() -> Path:
    """``ur_description`` inside the installed example-robot-data (never copied here)."""
    root = Path(pin.__file__).resolve().parents[4] / "share/example-robot-data/robots"
    path = root / "ur_description"
    if not path.is_dir():
        raise FileNotFoundError(
            f"{path} not found: install the 'example-robot-data' wheel (pip install -e .)"
        )
    return path


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


@dataclasses.dataclass(frozen=True, eq=False)
class KinematicChain:
    """A serial revolute chain as constant arrays (float64), base frame = world.

    Joint ``i`` (0-based) has world rotation ``R_i = R_{i-1} (A_i + sin q_i B_i +
    (1 - cos q_i) C_i)`` with ``A = R0``, ``B = R0 K``, ``C = R0 K^2`` (``K`` the skew matrix
    of the joint axis, Rodrigues) and origin ``o_i = o_{i-1} + R_{i-1} p0_i``.
    """

    A: np.ndarray  # [6, 3, 3]
    B: np.ndarray  # [6, 3, 3]
    C: np.ndarray  # [6, 3, 3]
    p0: np.ndarray  # [6, 3] joint placement translations (parent frame)
    axis: np.ndarray  # [6, 3] joint axes in the joint frame
    ee_R: np.ndarray  # [3, 3] EE rotation in the last joint frame
    ee_p: np.ndarray  # [3] EE translation in the last joint frame
    lower: np.ndarray  # [6] rad
    upper: np.ndarray  # [6] rad
    joint_names: tuple[str, ...]


class UR5:
    """Pinocchio model of the UR5 plus F/T sensor and plate; numpy, one configuration."""

    def __init__(self, cfg: RobotConfig) -> None:
        self.cfg = cfg
        desc = ur_description_dir()
        self.urdf_path = desc / "urdf" / cfg.urdf
        self.srdf_path = desc / "srdf" / cfg.srdf
        for key, path in (("urdf", self.urdf_path), ("srdf", self.srdf_path)):
            if not path.is_file():
                raise ConfigError(
                    f"params.yaml: robot.{key} = {path.name!r} not found in {path.parent}"
                )
        model, collision, visual = pin.buildModelsFromUrdf(
            str(self.urdf_path), package_dirs=[str(desc.parents[2])]
        )
        tool0 = model.getFrameId("tool0")
        f = model.frames[tool0]
        placement = f.placement * pin.SE3(np.eye(3), np.array([0.0, 0.0, cfg.tool_length]))
        self.ee_frame = model.addFrame(
            pin.Frame("ee", f.parentJoint, tool0, placement, pin.FrameType.OP_FRAME)
        )
        self.model = model
        self.collision_model = collision
        self.visual_model = visual
        self.data = model.createData()
        if model.nq != DOF:
            raise ConfigError(f"params.yaml: robot.urdf has {model.nq} joints, expected {DOF}")

    @functools.cached_property
    def digest(self) -> str:
        """Short SHA-256 of what a trained model depends on: the URDF and SRDF files and the
        ``robot:`` section (stored in checkpoints, checked when they are loaded)."""
        h = hashlib.sha256()
        h.update(self.urdf_path.read_bytes())
        h.update(self.srdf_path.read_bytes())
        h.update(repr(sorted(dataclasses.asdict(self.cfg).items())).encode())
        return h.hexdigest()[:16]

    # ---- Pinocchio reference API (one configuration) -------------------------------------
    def _update(self, q: np.ndarray) -> None:
        q = np.asarray(q, dtype=float)
        if q.shape != (DOF,):
            raise ValueError(f"q must have shape (6,), got {q.shape}")
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """EE position [3] (m) and rotation [3, 3] in the world frame."""
        self._update(q)
        M = self.data.oMf[self.ee_frame]
        return M.translation.copy(), M.rotation.copy()

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """6x6 EE Jacobian, LOCAL_WORLD_ALIGNED: rows (v [m/s], w [rad/s]) in world axes."""
        q = np.asarray(q, dtype=float)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return pin.getFrameJacobian(
            self.model, self.data, self.ee_frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        ).copy()

    def manipulability(self, q: np.ndarray) -> float:
        """The paper's ``manipulability``: sqrt(det(J J^T))."""
        J = self.jacobian(q)
        return float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))

    def joint_placements(self, q: np.ndarray) -> list[pin.SE3]:
        """World placement of joint frames 0 (universe/base) .. 6."""
        self._update(q)
        return [M.copy() for M in self.data.oMi]

    # ---- geometry for the capsule model --------------------------------------------------
    @functools.cached_property
    def link_meshes(self) -> dict[str, tuple[int, np.ndarray, np.ndarray]]:
        """Collision meshes: link -> (parent joint, vertices [V, 3] in joint frame, faces)."""
        out: dict[str, tuple[int, np.ndarray, np.ndarray]] = {}
        for go in self.collision_model.geometryObjects:
            geom = go.geometry
            if not hasattr(geom, "vertices"):
                continue  # primitive placeholders (the URDF's ee_link box)
            v = np.asarray(geom.vertices(), dtype=float) * np.asarray(go.meshScale)
            M = go.placement
            v = v @ M.rotation.T + M.translation
            tris = np.array(
                [[t[0], t[1], t[2]] for t in (geom.tri_indices(i) for i in range(geom.num_tris))],
                dtype=np.int64,
            )
            link = self.model.frames[go.parentFrame].name
            out[link] = (int(go.parentJoint), v, tris)
        return out

    @functools.cached_property
    def visual_meshes(self) -> list[tuple[str, int, np.ndarray, np.ndarray]]:
        """Visual meshes (the URDF's ``.dae`` files, as drawn by a viewer): ``(link, parent
        joint 0..6, vertices [V, 3] m in the joint frame, triangles [F, 3])`` per link."""
        out = []
        for go in self.visual_model.geometryObjects:
            geom = go.geometry
            if not hasattr(geom, "vertices"):
                continue
            v = np.asarray(geom.vertices(), dtype=float) * np.asarray(go.meshScale)
            M = go.placement
            tris = np.array(
                [[t[0], t[1], t[2]] for t in (geom.tri_indices(i) for i in range(geom.num_tris))],
                dtype=np.int64,
            )
            link = self.model.frames[go.parentFrame].name
            out.append((link, int(go.parentJoint), v @ M.rotation.T + M.translation, tris))
        return out

    @functools.cached_property
    def srdf_disabled_pairs(self) -> set[frozenset[str]]:
        """Link pairs the SRDF marks as never colliding."""
        root = ET.parse(self.srdf_path).getroot()
        return {
            frozenset((e.get("link1"), e.get("link2"))) for e in root.iter("disable_collisions")
        }

    @functools.cached_property
    def chain(self) -> KinematicChain:
        """Constant arrays for :mod:`hatraj.robot.kinematics`, with the URDF's joint limits."""
        model = self.model
        A, B, C, p0, axes = [], [], [], [], []
        for i in range(1, model.njoints):
            short = model.joints[i].shortname()
            if short.startswith("JointModelRevoluteUnaligned"):
                axis = np.asarray(model.joints[i].extract().axis, dtype=float)
            elif short[-2:] in _AXES and short.startswith("JointModelR"):
                axis = np.eye(3)[_AXES[short[-2:]]]
            else:
                raise ValueError(f"unsupported joint type {short} for joint {model.names[i]}")
            if model.parents[i] != i - 1:
                raise ValueError("only serial chains are supported")
            K = _skew(axis)
            R0 = model.jointPlacements[i].rotation
            A.append(R0.copy())
            B.append(R0 @ K)
            C.append(R0 @ K @ K)
            p0.append(model.jointPlacements[i].translation.copy())
            axes.append(axis)
        ee = model.frames[self.ee_frame]
        if ee.parentJoint != model.njoints - 1:
            raise ValueError("EE frame must hang from the last joint")
        lower = np.asarray(model.lowerPositionLimit, dtype=float)
        upper = np.asarray(model.upperPositionLimit, dtype=float)
        if not (np.isfinite(lower).all() and np.isfinite(upper).all() and (lower < upper).all()):
            raise ConfigError(
                f"params.yaml: robot.urdf = {self.urdf_path.name!r} gives no finite joint limits "
                f"(lower {lower.tolist()}, upper {upper.tolist()}): name a URDF with <limit> tags"
            )
        return KinematicChain(
            A=np.stack(A),
            B=np.stack(B),
            C=np.stack(C),
            p0=np.stack(p0),
            axis=np.stack(axes),
            ee_R=ee.placement.rotation.copy(),
            ee_p=ee.placement.translation.copy(),
            lower=lower.copy(),
            upper=upper.copy(),
            joint_names=tuple(model.names[1:]),
        )
