"""The planner users call: load a trained checkpoint, plan on their own scenes.

>>> planner = Planner.load("models/consistency-jerk.ckpt")          # doctest: +SKIP
>>> result = planner.plan(scene, n_candidates=150)                  # doctest: +SKIP
>>> result.trajectory.shape                                         # (T, 6) rad

A consistency checkpoint holds its teacher too, so ``sampler="diffusion"`` (200 guided DDPM
steps with the teacher) works from the same file; a diffusion checkpoint supports only
``sampler="diffusion"``. Inference settings (guidance, tolerances) come from the
``guidance``, ``consistency_guidance`` and ``evaluate`` sections of a params file.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hatraj.collision import CollisionModel
from hatraj.components import make_collision_model
from hatraj.config import ConfigError, load_params
from hatraj.consistency import ConsistencyDistiller
from hatraj.ddpm import DiffusionPlanner
from hatraj.evaluate import baseline_planner, check_and_select, evaluation_context
from hatraj.sampling import Condition, constraint_cost
from hatraj.scene import Scene, SceneError

__all__ = ["PlanResult", "Planner"]


@dataclasses.dataclass
class PlanResult:
    """The best trajectory of one scene and how it was found."""

    scene_id: str
    trajectory: np.ndarray | None  # [T, 6] rad; None when nothing passed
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

    def to_json(self) -> dict[str, Any]:
        """The CLI's output line."""
        return {
            "scene_id": self.scene_id,
            "success": self.success,
            "success_strict": self.success_strict,
            "trajectory": None if self.trajectory is None else self.trajectory.tolist(),
            "dt": self.dt,
            "position_error_m": _num(self.position_error_m),
            "orientation_error_deg": _num(self.orientation_error_deg),
            "min_clearance_m": _num(self.min_clearance_m),
            "manipulability": _num(self.manipulability),
            "n_valid_candidates": self.n_valid_candidates,
            "inference_ms": self.timing_ms.get("total", 0.0),
            "timing_ms": self.timing_ms,
            "fallback_used": self.fallback_used,
            "sampler": self.sampler,
        }


def _num(v: float) -> float | None:
    return None if v != v else float(v)


def _device(device: str) -> torch.device:
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"device {device!r} requested but CUDA is not available")
    return torch.device(device)


class Planner:
    """A trained diffusion or consistency planner with the project's collision model."""

    def __init__(
        self,
        consistency: ConsistencyDistiller | None,
        diffusion: DiffusionPlanner,
        collision: CollisionModel,
        params: Mapping[str, Any],
    ) -> None:
        self.consistency = consistency
        self.diffusion = diffusion
        self.collision = collision
        self.params = params
        ctx = evaluation_context(params)
        self.eval_cfg = ctx["cfg"]
        self.guidance = ctx["guidance"]
        self.cm_guidance = ctx["cm_guidance"]
        self.dt = ctx["jerk"].dt
        self._ctx = ctx
        self._fallback = None

    @property
    def device(self) -> torch.device:
        return self.diffusion.device

    @classmethod
    def load(
        cls,
        checkpoint: str | Path,
        device: str = "auto",
        params: str | Path | Mapping[str, Any] = "params.yaml",
    ) -> Planner:
        """Load a ``.ckpt`` (consistency or diffusion) or an MLflow URI (``runs:/...``,
        ``models:/...``) whose artifacts hold one."""
        checkpoint = str(checkpoint)
        if "://" in checkpoint or checkpoint.startswith(("runs:/", "models:/")):
            import mlflow

            local = mlflow.artifacts.download_artifacts(checkpoint)
            cands = sorted(Path(local).rglob("*.ckpt")) if Path(local).is_dir() else [local]
            if not cands:
                raise FileNotFoundError(f"{checkpoint}: no .ckpt file among its artifacts")
            checkpoint = str(cands[0])
        path = Path(checkpoint)
        if not path.is_file():
            raise FileNotFoundError(
                f"{path}: checkpoint not found (train with `dvc repro`, or pass --checkpoint)"
            )
        p = params if isinstance(params, Mapping) else load_params(params)
        dev = _device(device)
        try:
            ckpt = torch.load(path, map_location="cpu", weights_only=False)
            hp = ckpt["hyper_parameters"]
        except Exception as exc:  # not a Lightning checkpoint
            raise ValueError(f"{path}: not a hatraj checkpoint ({exc})") from exc
        for key in ("guidance", "consistency_guidance", "evaluate", "jerk"):
            if key not in p:
                raise ConfigError(f"params: section '{key}' is needed by the planner")
        ip = dict(p)
        ip.update(robot=hp["robot"], collision=hp["collision"])
        collision = make_collision_model(ip)
        if "distill" in hp:
            cm = ConsistencyDistiller.from_checkpoint(path).to(dev)
            teacher = DiffusionPlanner(cm.teacher, cm.normalizer, cm.chain, _teacher_hp(hp))
            return cls(cm, teacher.to(dev), collision, ip)
        if "train" in hp:
            return cls(None, DiffusionPlanner.from_checkpoint(path).to(dev), collision, ip)
        raise ValueError(f"{path}: not a hatraj diffusion or consistency checkpoint")

    # ---- planning ------------------------------------------------------------------------
    def check_scene(self, scene: Scene) -> None:
        """Raise :class:`SceneError` if q_start is not a valid configuration here."""
        reason = int(self.collision.invalid_reason(scene.q_start, scene.capsules))
        if reason >= 0:
            from hatraj.collision import REASONS

            raise SceneError(
                f"scene '{scene.scene_id}': 'q_start' is not a valid configuration "
                f"({REASONS[reason]} check fails); move the start out of collision"
            )

    def plan(
        self,
        scene: Scene,
        n_candidates: int = 150,
        sampler: str = "consistency",
        steps: Sequence[int] | int | None = None,
        seed: int | None = None,
        fallback: str | None = None,
    ) -> PlanResult:
        """Sample ``n_candidates`` guided candidates, check them (paper and strict), return
        the strict max-manipulability one (``steps``: the consistency timesteps, or an int M
        for M evenly spaced ones; ignored by diffusion). ``fallback="rrtconnect"`` plans with
        OMPL when no candidate passes."""
        return self.plan_batch([scene], n_candidates, sampler, steps, seed, fallback)[0]

    def _timesteps(self, steps: Sequence[int] | int | None) -> tuple[int, ...] | None:
        if steps is None:
            return None
        K = self.diffusion.sched.steps
        if isinstance(steps, int):
            if steps < 1:
                raise ValueError(f"steps must be >= 1, got {steps}")
            return tuple(int(np.rint(v)) for v in np.linspace(K - 1, 0, steps))
        return tuple(int(s) for s in steps)

    def plan_batch(
        self,
        scenes: Sequence[Scene],
        n_candidates: int = 150,
        sampler: str = "consistency",
        steps: Sequence[int] | int | None = None,
        seed: int | None = None,
        fallback: str | None = None,
    ) -> list[PlanResult]:
        """Plan several scenes with one batched sampler call (``S * n`` candidates)."""
        if sampler not in ("consistency", "diffusion"):
            raise ValueError(f"sampler must be 'consistency' or 'diffusion', got {sampler!r}")
        if sampler == "consistency" and self.consistency is None:
            raise ValueError("this is a diffusion checkpoint: use sampler='diffusion'")
        if fallback not in (None, "rrtconnect"):
            raise ValueError(f"fallback must be None or 'rrtconnect', got {fallback!r}")
        if not scenes:
            return []
        dev = self.device
        cond = Condition.from_scenes(scenes).to(dev)
        cost = constraint_cost(self.collision, cond.repeat(n_candidates))
        gen = torch.Generator(device=dev).manual_seed(
            int(seed) if seed is not None else self.eval_cfg.seed
        )
        stats: dict[str, float] = {}
        t0 = time.perf_counter()
        if sampler == "consistency":
            res = self.consistency.sample(
                cond,
                n_candidates,
                cost,
                self.cm_guidance,
                gen,
                timesteps=self._timesteps(steps),
                stats=stats,
            )
        else:
            res = self.diffusion.sample(cond, n_candidates, cost, self.guidance, gen, stats=stats)
        trajs = res.trajectories.double().cpu().numpy()
        t_sample = time.perf_counter() - t0
        out = []
        for i, s in enumerate(scenes):
            q = trajs[i]
            q[:, 0] = s.q_start
            out.append(
                self._select(
                    s,
                    q,
                    t_sample / len(scenes),
                    stats.get("guidance_s", 0.0) / len(scenes),
                    fallback,
                    sampler,
                )
            )
        return out

    def _select(
        self,
        scene: Scene,
        cands: np.ndarray,
        t_sample: float,
        t_guide: float,
        fallback: str | None,
        sampler: str,
    ) -> PlanResult:
        t0 = time.perf_counter()
        chk = check_and_select(self.collision, scene, cands, self.eval_cfg)
        t1 = time.perf_counter()
        best = chk["best_strict"]
        used = False
        t_fb = 0.0
        if best < 0 and fallback == "rrtconnect":
            t2 = time.perf_counter()
            if self._fallback is None:
                from hatraj.planning import seed_ompl

                seed_ompl(self.eval_cfg.seed)
                self._fallback = baseline_planner(
                    "rrtconnect",
                    self.collision,
                    self._ctx["ik"],
                    self._ctx["generate"],
                    self.eval_cfg.rrtconnect_iterations,
                    self.eval_cfg.seed,
                )
            fb = self._fallback(scene)
            t_fb = time.perf_counter() - t2
            if len(fb):
                fchk = check_and_select(self.collision, scene, fb, self.eval_cfg)
                if fchk["best_strict"] >= 0:
                    cands, chk, best, used = fb, fchk, fchk["best_strict"], True
        sel = best if best >= 0 else chk["best_paper"]
        t_select = time.perf_counter() - t1 - t_fb
        traj = cands[sel] if sel >= 0 else None
        clearance = float("nan")
        if traj is not None:
            dense = self.collision.densify(traj[None])[0]
            clearance = float(self.collision.clearance(dense, scene.capsules).min())
        timing = {
            "sampling": 1e3 * t_sample,
            "guidance": 1e3 * t_guide,
            "checks": 1e3 * (t1 - t0),
            "selection": 1e3 * max(t_select, 0.0),
            "fallback": 1e3 * t_fb,
        }
        timing["total"] = (
            timing["sampling"] + timing["checks"] + timing["selection"] + timing["fallback"]
        )
        return PlanResult(
            scene_id=scene.scene_id,
            trajectory=traj,
            dt=self.dt,
            success=bool(chk["best_paper"] >= 0),
            success_strict=bool(best >= 0),
            position_error_m=float(chk["pos_err"][sel]) if sel >= 0 else float("nan"),
            orientation_error_deg=math.degrees(float(chk["ang_err"][sel]))
            if sel >= 0
            else float("nan"),
            min_clearance_m=clearance,
            manipulability=float(chk["manip"][sel]) if sel >= 0 else float("nan"),
            n_valid_candidates=int(chk["strict"].sum()),
            timing_ms=timing,
            fallback_used=used,
            sampler="rrtconnect" if used else sampler,
        )


def _teacher_hp(hp: Mapping[str, Any]) -> dict[str, Any]:
    """Hyper-parameters of the teacher inside a consistency checkpoint."""
    out = dict(hp)
    out["lambda_jerk"] = hp.get("lambda_jerk", 0.0)
    return out
