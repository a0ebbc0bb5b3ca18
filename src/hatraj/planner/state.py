"""What one planner call carries: the user's result (:class:`PlanResult`), a replan's warm
start (:class:`WarmStart`), the validated call options (``_Call``) and each scene's state
through the stages (``_Job``), and the device a planner runs on."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import torch

from hatraj.core.config import (
    ExecutionConfig,
    PlannerConfig,
)
from hatraj.data.scene import Scene
from hatraj.execution import Motion
from hatraj.planner.selection import (
    Selection,
)
from hatraj.robot.ik import IKResult

__all__ = ["PlanResult", "WarmStart", "resolve_device"]


@dataclasses.dataclass
class PlanResult:
    """The best trajectory of one scene and how it was found."""

    scene_id: str
    trajectory: np.ndarray | None  # [T, 6] rad; only when strictly valid (None: failed)
    dt: float  # s between waypoints
    success: bool  # paper criterion (5 cm / 10 deg)
    success_strict: bool  # + start, limits, dense collision check
    position_error_m: float
    orientation_error_deg: float
    min_clearance_m: float
    manipulability: float
    n_valid_candidates: int  # strict passes
    timing_ms: dict[str, float]  # sampling, guidance, checks, selection, fallback, total
    fallback_used: bool
    sampler: str
    q_goal: np.ndarray | None = None  # [6] the IK goal configuration the plan aimed at
    selection: Selection | None = None  # candidate checks (all candidates when full_check)
    selection_unrefined: Selection | None = None  # the same before refinement (full_check)
    warnings: list[str] = dataclasses.field(default_factory=list)
    # a failed plan: the best paper-criterion candidate (never to be executed) and why not
    rejected_trajectory: np.ndarray | None = None  # [T, 6] rad
    failure: str = ""  # "" when success_strict; else the check that fails, for a user
    motion: Motion | None = None  # the trajectory timed within the limits (execution.*)
    candidates: np.ndarray | None = None  # [n, T, 6] rad, every candidate (full_check only)

    def to_json(self) -> dict[str, Any]:
        """The CLI's output line."""
        return {
            "scene_id": self.scene_id,
            "success": self.success,
            "success_strict": self.success_strict,
            "trajectory": None if self.trajectory is None else self.trajectory.tolist(),
            "failure": self.failure or None,
            "rejected_trajectory": None
            if self.rejected_trajectory is None
            else self.rejected_trajectory.tolist(),
            "dt": self.dt,
            "motion": None if self.motion is None else self.motion.to_json(),
            "position_error_m": _num(self.position_error_m),
            "orientation_error_deg": _num(self.orientation_error_deg),
            "min_clearance_m": _num(self.min_clearance_m),
            "manipulability": _num(self.manipulability),
            "n_valid_candidates": self.n_valid_candidates,
            "inference_ms": self.timing_ms.get("total", 0.0),
            "timing_ms": self.timing_ms,
            "fallback_used": self.fallback_used,
            "sampler": self.sampler,
            "warnings": list(self.warnings),
        }


@dataclasses.dataclass(frozen=True)
class WarmStart:
    """A warm start for one scene of :meth:`Planner.plan_batch` (a replan): ``prior
    [T, 6]`` (rad) a trajectory to try first (its ends set to the scene's start and goal),
    then ``sdedit`` candidates made from it by the consistency model at ``timestep`` (noised
    there, one step; SDEdit); ``q_goal_near [6]``: of the IK goal's valid solutions take
    the closest to it, each joint turned the shorter way round (keeps a moving goal on one
    IK branch; the robot's own configuration: the shortest motion) instead of the most
    manipulable."""

    prior: np.ndarray | None = None
    sdedit: int = 0
    timestep: int = 0
    q_goal_near: np.ndarray | None = None


_CALL_STAGES = (
    "ik", "warm_start", "sampling", "checks", "correction", "refinement", "fallback", "time_law",
)  # fmt: skip
_EXHAUSTIVE_ORDER = ("refine", "fallback")  # anytime=False: every candidate in one round


@dataclasses.dataclass(frozen=True)
class _Call:
    """The validated options of one :meth:`Planner.plan_batch` call."""

    n: int
    rounds: tuple[int, ...]  # candidates sampled per round (the anytime search: first, rest)
    sampler: str
    steps: tuple[int, ...] | None
    seed: int
    fallback: str
    refine: bool
    deadline_ms: float
    anytime: bool
    order: tuple[str, ...]  # the steps after the first batch (planner.order)
    cfg: PlannerConfig  # the anytime settings of the call (planner:, or a replan's)
    timed: bool = True  # a selection counts only once the time law accepts its motion
    rate_hz: float | None = None  # the motion's sample rate (None: execution.rate_hz)
    execution: ExecutionConfig | None = None  # the time law's settings (None: execution:)
    start_velocity: np.ndarray | None = None  # [6] rad/s at the start (None: at rest)


@dataclasses.dataclass
class _Job:
    """One scene's state through the stages of a call."""

    scene: Scene
    sampler: str
    warnings: list[str] = dataclasses.field(default_factory=list)
    ik: IKResult | None = None
    q_goal: np.ndarray | None = None  # [6] rad
    q: torch.Tensor | None = None  # [m, T, 6] the sampler's candidates (float32, device)
    cands: np.ndarray | None = None  # [m, T, 6] the same, float64, exact ends
    invalid: np.ndarray | None = None  # [m] found strictly invalid already
    corrected: np.ndarray | None = None  # [m] given to the correct step already (or its copy)
    selection: Selection | None = None
    unrefined: np.ndarray | None = None  # [m, T, 6] the candidates before refinement
    refined: bool = False
    fallback_used: bool = False
    fallback_failure: str = ""
    escape: np.ndarray | None = None  # [k, 6] the way out of a start in the margin (k = 2),
    #   or the start alone [1, 6]; None until asked for (_Stages._escape_prefix)
    escape_failure: str = ""  # why there is none
    motion: Motion | None = None  # the selected candidate timed (timed calls)
    time_rejected: list[str] = dataclasses.field(default_factory=list)  # why, per rejection
    timing: dict[str, float] = dataclasses.field(
        default_factory=lambda: dict.fromkeys((*_CALL_STAGES, "guidance", "checks_full"), 0.0)
    )

    @property
    def found(self) -> bool:
        return self.selection is not None and self.selection.best_strict >= 0

    def add(self, q: torch.Tensor, cands: np.ndarray, corrected: bool = False) -> None:
        """Append a round of candidates (``q [k, T, 6]``, ``cands [k, T, 6]``; ``corrected``:
        the round is the correct step's copies, not to be corrected again)."""
        mark = np.full(len(cands), corrected)
        if self.q is None:
            self.q, self.cands = q, cands
            self.invalid, self.corrected = np.zeros(len(cands), bool), mark
            return
        self.q = torch.cat([self.q, q])
        self.cands = np.concatenate([self.cands, cands])
        self.invalid = np.concatenate([self.invalid, np.zeros(len(cands), bool)])
        self.corrected = np.concatenate([self.corrected, mark])

    def use_fallback(self, cands: np.ndarray, selection: Selection, motion: Motion | None) -> None:
        self.cands, self.selection, self.fallback_used = cands, selection, True
        self.invalid = selection.checked & ~selection.strict
        self.corrected = np.zeros(len(cands), bool)
        self.motion = motion


def _num(v: float) -> float | None:
    return None if v != v else float(v)


def resolve_device(device: str, where: str = "device") -> torch.device:
    """``auto`` (CUDA when available, else CPU), ``cpu``, ``cuda`` or ``cuda:N``; a CUDA
    request without CUDA is a ``ValueError`` naming ``where``."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"{where} = {device!r} requested but no CUDA device is available")
    return torch.device(device)
