"""The typed sections of planning and its evaluation: ``evaluate``, ``smoothing``,
``refine``, ``viewer``, ``execution``, ``planner``, ``follow``."""

from __future__ import annotations

import dataclasses
import math

from hatraj.core.sections_data import FAMILIES
from hatraj.core.typed import _require

__all__ = [
    "CorrectionConfig",
    "EvaluateConfig",
    "ExecutionConfig",
    "FollowConfig",
    "MonitorConfig",
    "PlannerConfig",
    "RefineConfig",
    "SmoothingConfig",
    "ViewerConfig",
]


@dataclasses.dataclass(frozen=True)
class EvaluateConfig:
    """``evaluate:`` the paper's protocol (section IV) plus strict validity and baselines."""

    n_candidates: int  # candidates per scene per learned method (paper: 150)
    test_scenes: int  # test scenes for consistency models and baselines; -1 = all
    diffusion_scenes: int  # test scenes for the 200-step diffusion rows; -1 = all
    position_tol: float  # m (paper: 0.05)
    orientation_tol_deg: float  # deg (paper: 10)
    seed: int
    warmup: int  # untimed warm-up calls per learned method
    diffusion_warmup: int  # of the 200-step diffusion rows (0: the consistency warm-up of the
    #   same planner warms every shared part; a teacher call is ~2 min on a CPU)
    exec_jerk_candidates: int  # per scene: candidates (and strictly valid ones) timed by the
    #   time law for the jerk claim at executable timing; 0 = off
    baselines: tuple[str, ...]  # any of "ik_line", "ik_line_refined", "rrtconnect", "rrtstar"
    rrtconnect_iterations: int
    device: str  # "auto", "cpu" or "cuda"
    precision: str  # of the sampler's network: "32-true" or "bf16-mixed" (autocast)
    figures: bool
    success_at: tuple[int, ...]  # strict success also reported with only the first n candidates
    shifted_families: tuple[str, ...]  # new-scene families planned by every call (metrics.json)
    shifted_scenes: int  # scenes per family (0: none)
    shifted_seed: int  # their draw's seed (not generate.seed)

    def check(self, name: str) -> None:
        _require(self.n_candidates >= 1, f"{name}.n_candidates", "must be >= 1")
        _require(self.shifted_scenes >= 0, f"{name}.shifted_scenes", "must be >= 0 (0: none)")
        for f in self.shifted_families:
            _require(
                f in FAMILIES,
                f"{name}.shifted_families",
                f"entries must be among {', '.join(FAMILIES)} (got {f!r})",
            )
        _require(
            len(self.success_at) >= 1 and all(n >= 1 for n in self.success_at),
            f"{name}.success_at",
            "must be a non-empty list of candidate counts >= 1",
        )
        _require(
            self.test_scenes == -1 or self.test_scenes >= 1,
            f"{name}.test_scenes",
            "must be -1 (all) or >= 1",
        )
        _require(
            self.diffusion_scenes == -1 or self.diffusion_scenes >= 0,
            f"{name}.diffusion_scenes",
            "must be -1 (all) or >= 0",
        )
        _require(self.position_tol > 0, f"{name}.position_tol", "must be > 0")
        _require(self.orientation_tol_deg > 0, f"{name}.orientation_tol_deg", "must be > 0")
        _require(self.warmup >= 0, f"{name}.warmup", "must be >= 0")
        _require(self.diffusion_warmup >= 0, f"{name}.diffusion_warmup", "must be >= 0")
        _require(self.exec_jerk_candidates >= 0, f"{name}.exec_jerk_candidates", "must be >= 0")
        for b in self.baselines:
            _require(
                b in ("ik_line", "ik_line_refined", "rrtconnect", "rrtstar"),
                f"{name}.baselines",
                f"entries must be ik_line, ik_line_refined, rrtconnect or rrtstar (got {b!r})",
            )
        _require(self.rrtconnect_iterations >= 1, f"{name}.rrtconnect_iterations", "must be >= 1")
        _require(
            self.device in ("auto", "cpu", "cuda"), f"{name}.device", "must be auto, cpu or cuda"
        )
        _require(
            self.precision in ("32-true", "bf16-mixed"),
            f"{name}.precision",
            "must be 32-true or bf16-mixed",
        )


@dataclasses.dataclass(frozen=True)
class SmoothingConfig:
    """``smoothing:`` low-pass projection of every sampled candidate: its deviation from
    the joint line between its own ends keeps only the lowest ``modes`` sine modes (ends
    exactly kept); 0 = off (the paper). ``in_sampler``: also project the clean estimate at
    every sampler step (guidance then acts on the smooth trajectory), not only the output."""

    modes: int
    in_sampler: bool

    def check(self, name: str) -> None:
        _require(self.modes >= 0, f"{name}.modes", "must be >= 0 (0 = off)")


@dataclasses.dataclass(frozen=True)
class RefineConfig:
    """``refine:`` trajectory optimisation of sampled candidates (DiffusionSeeder-style)."""

    enabled: bool
    candidates: int  # the lowest-cost candidates per scene that are refined; -1 = all
    iterations: int  # L-BFGS iterations on the interior waypoints
    lr: float  # L-BFGS initial step (1 = the quasi-Newton step)
    smooth_weight: float  # weight of sum ||q_{t+1} - 2 q_t + q_{t-1}||^2 (rad^2) vs C (m^2)
    jerk_weight: float  # weight of sum ||third difference of q||^2 (rad^2) vs C (m^2)
    upsample: int  # the cost is evaluated on every segment at this many sub-steps
    modes: int  # 0: every interior waypoint is free; K > 0: a correction in K sine modes

    def check(self, name: str) -> None:
        _require(
            self.candidates == -1 or self.candidates >= 1,
            f"{name}.candidates",
            "must be -1 (all) or >= 1",
        )
        _require(self.iterations >= 0, f"{name}.iterations", "must be >= 0")
        _require(self.lr > 0, f"{name}.lr", "must be > 0")
        _require(self.smooth_weight >= 0, f"{name}.smooth_weight", "must be >= 0")
        _require(self.jerk_weight >= 0, f"{name}.jerk_weight", "must be >= 0")
        _require(self.upsample >= 1, f"{name}.upsample", "must be >= 1")
        _require(self.modes >= 0, f"{name}.modes", "must be >= 0 (0 = waypoint space)")


@dataclasses.dataclass(frozen=True)
class CorrectionConfig:
    """``correction:`` the anytime call's ``correct`` step (``planner.order``): grazing
    candidates pushed out of the margin on the compiled capsule distances
    (:mod:`hatraj.planner.correction`)."""

    steps: int  # descent steps at most
    step_rad: float  # rad: a candidate's largest joint move per step
    margin: float  # m: waypoints closer than this are pushed (collision.clearance + 1 cm)
    spread: int  # passes of a (1, 2, 1) / 4 filter spreading each push onto the neighbours
    candidates: int  # at most this many failed candidates corrected, the least colliding
    #   first (by the hinge cost); -1 = all

    def check(self, name: str) -> None:
        _require(self.steps >= 1, f"{name}.steps", "must be >= 1")
        _require(
            self.candidates == -1 or self.candidates >= 1,
            f"{name}.candidates",
            "must be -1 (all) or >= 1",
        )
        _require(self.spread >= 0, f"{name}.spread", "must be >= 0")
        _require(self.step_rad > 0, f"{name}.step_rad", "must be > 0 (rad)")
        _require(self.margin > 0, f"{name}.margin", "must be > 0 (m)")


@dataclasses.dataclass(frozen=True)
class ViewerConfig:
    """``viewer:`` the interactive 3-D viewer (``hatraj show --html``, ``reports/viewer/``)."""

    scenes: int  # test scenes evaluate writes a viewer for (all methods in each); 0 = none
    mesh_cell: float  # m: the visual meshes are simplified by vertex clustering to this cell
    capsule_segments: int  # facets around each drawn capsule

    def check(self, name: str) -> None:
        _require(self.scenes >= 0, f"{name}.scenes", "must be >= 0 (0 = no viewers)")
        _require(self.mesh_cell > 0, f"{name}.mesh_cell", "must be > 0 (m)")
        _require(self.capsule_segments >= 3, f"{name}.capsule_segments", "must be >= 3")


@dataclasses.dataclass(frozen=True)
class ExecutionConfig:
    """``execution:`` the time law that makes a planned path a motion the robot can run."""

    velocity_limits: tuple[float, ...]  # rad/s per joint (UR5 URDF)
    acceleration_limits: tuple[float, ...]  # rad/s^2 per joint
    jerk_limits: tuple[float, ...]  # rad/s^3 per joint
    rate_hz: float  # controller rate the motion is sampled at (125 CB3, 500 e-Series)
    gridpoints: int  # TOPP-RA discretization points along the path
    jerk_filter: bool  # TOPP-RA's profile averaged over 2 a / j s (false: uniform stretch only)
    acceleration_scaling: float  # of the acceleration and jerk limits the time law may use
    human_speed: float  # m/s, approach speed of the human (ISO 13855 hand: 2.0)
    reaction_time: float  # s, robot reaction time T_r (ISO/TS 15066)
    stopping_time: float  # s, robot stopping time T_s
    intrusion: float  # m, intrusion distance C
    uncertainty: float  # m, position uncertainties of human and robot, Z_d + Z_r
    collaborative_speed: float  # m/s a point may always move toward the human (0 = strict SSM)
    separation: bool  # apply the speed-and-separation bound as a velocity constraint
    servoj_lookahead: float  # s, URScript servoj lookahead_time (0.03 - 0.2)
    servoj_gain: float  # URScript servoj gain (100 - 2000)
    sim_kp: float  # N m/rad, MuJoCo joint servo stiffness (simulated execution)
    sim_kv: float  # N m s/rad, its velocity feed-forward gain
    sim_timestep: float  # s, MuJoCo physics step

    def check(self, name: str) -> None:
        for key in ("velocity_limits", "acceleration_limits", "jerk_limits"):
            v = getattr(self, key)
            _require(len(v) == 6, f"{name}.{key}", "must list 6 values (one per joint)")
            _require(all(x > 0 for x in v), f"{name}.{key}", "must be > 0")
        _require(self.rate_hz > 0, f"{name}.rate_hz", "must be > 0 (Hz)")
        _require(self.gridpoints >= 2, f"{name}.gridpoints", "must be >= 2")
        _require(
            0 < self.acceleration_scaling <= 1,
            f"{name}.acceleration_scaling",
            "must be in (0, 1]: the fraction of the acceleration and jerk limits the time law "
            "may use",
        )
        for key in ("human_speed", "reaction_time", "stopping_time", "intrusion"):
            _require(getattr(self, key) >= 0, f"{name}.{key}", "must be >= 0")
        _require(self.uncertainty >= 0, f"{name}.uncertainty", "must be >= 0")
        _require(self.collaborative_speed >= 0, f"{name}.collaborative_speed", "must be >= 0")
        _require(
            0.03 <= self.servoj_lookahead <= 0.2, f"{name}.servoj_lookahead", "must be 0.03-0.2 s"
        )
        _require(100 <= self.servoj_gain <= 2000, f"{name}.servoj_gain", "must be 100-2000")
        _require(self.sim_kp > 0, f"{name}.sim_kp", "must be > 0 (N m/rad)")
        _require(self.sim_kv >= 0, f"{name}.sim_kv", "must be >= 0 (N m s/rad)")
        _require(
            0 < self.sim_timestep <= 1.0 / self.rate_hz,
            f"{name}.sim_timestep",
            f"must be > 0 and at most one controller period (1 / {name}.rate_hz): lower it "
            f"or lower {name}.rate_hz",
        )


def _check_order(order: tuple[str, ...], where: str) -> None:
    """An anytime call's steps after its first batch: each a known step, distinct but for
    ``correct`` (once per round: after the first batch, after ``more_candidates``)."""
    steps = ("escape", "correct", "other_goals", "more_candidates", "refine", "fallback")
    once = [st for st in order if st != "correct"]
    _require(
        all(st in steps for st in order)
        and len(set(once)) == len(once)
        and order.count("correct") <= 2,
        where,
        f"must list steps among {', '.join(steps)}, each once (correct at most twice: after "
        "the first batch and after more_candidates)",
    )


@dataclasses.dataclass(frozen=True)
class PlannerConfig:
    """``planner:`` the product's call (``Planner.plan``, ``hatraj plan``): an anytime
    search within a deadline (evaluate's method rows check every candidate instead)."""

    deadline_ms: float  # a call returns within this (+ one bounded step); 0 = no deadline
    first_candidates: int  # sampled and checked first; the rest of n only when none passes
    round_size: int  # the rest sampled at most this many a scene per network call (0: at once)
    order: tuple[str, ...]  # steps after the first batch while none passes: escape, correct,
    #   other_goals, more_candidates, refine, fallback (each once; correct at most twice)
    fallback: str  # none | rrtconnect: OMPL inside the deadline when no candidate passes
    fallback_reserve_ms: float  # of the deadline kept for the fallback (earlier stages stop)
    fallback_modes: tuple[int, ...]  # sine modes of the fallback path's smoothed copies
    fallback_range: float  # rad, RRTConnect's extension length; 0 = OMPL's (0.2 x box diagonal)
    refine_patience: int  # refinement stops after this many iterations without a better cost
    refine_min_improvement: float  # relative decrease of the cost that counts as better
    threads: int  # torch CPU threads for the network; 0 = torch's default
    line_candidate: bool  # the straight joint line start -> IK goal joins the first batch
    line_first: bool  # the line checked before sampling: where it passes, no network call
    escape_steps: tuple[float, ...]  # rad: straight moves tried out of a start in the margin
    escape_directions: int  # random directions tried at each step (after the cost gradient)
    goal_alternatives: int  # further IK solutions aimed at (other_goals, the fallback's set)
    goal_alternatives_first: int  # of them sampled in other_goals' first network call (0: all)
    goal_turns: bool  # the fallback's goals also with one joint turned 2 pi, the shorter way
    turned_goal: str  # none | first | last: other_goals aims at the goal turned nearest the start

    def check(self, name: str) -> None:
        _require(self.deadline_ms >= 0, f"{name}.deadline_ms", "must be >= 0 (0 = none)")
        _require(
            self.fallback_range >= 0,
            f"{name}.fallback_range",
            "must be >= 0 (rad; 0: OMPL's default, 0.2 x the joint box's diagonal)",
        )
        _require(
            self.goal_alternatives >= 0,
            f"{name}.goal_alternatives",
            "must be >= 0 (0: the max-manipulability IK goal only)",
        )
        _require(
            self.goal_alternatives_first >= 0,
            f"{name}.goal_alternatives_first",
            "must be >= 0 (0: every alternative's batch in one network call)",
        )
        _require(
            self.turned_goal in ("none", "first", "last"),
            f"{name}.turned_goal",
            "must be 'none', 'first' or 'last' (where other_goals puts the turned goal)",
        )
        _require(self.first_candidates >= 1, f"{name}.first_candidates", "must be >= 1")
        _require(
            self.round_size >= 0,
            f"{name}.round_size",
            "must be >= 0 (0: the rest of the candidates in one network call)",
        )
        _check_order(self.order, f"{name}.order")
        _require(
            self.fallback in ("none", "rrtconnect"),
            f"{name}.fallback",
            "must be 'none' or 'rrtconnect'",
        )
        _require(self.fallback_reserve_ms >= 0, f"{name}.fallback_reserve_ms", "must be >= 0")
        _require(
            all(m >= 1 for m in self.fallback_modes),
            f"{name}.fallback_modes",
            "must list sine-mode counts >= 1 ([] = the shortcut path only)",
        )
        _require(
            len(self.escape_steps) >= 1 and all(0 < x <= math.pi for x in self.escape_steps),
            f"{name}.escape_steps",
            "must list joint moves in (0, pi] rad",
        )
        _require(self.escape_directions >= 0, f"{name}.escape_directions", "must be >= 0")
        _require(self.refine_patience >= 1, f"{name}.refine_patience", "must be >= 1")
        _require(
            0 <= self.refine_min_improvement < 1,
            f"{name}.refine_min_improvement",
            "must be in [0, 1)",
        )
        _require(self.threads >= 0, f"{name}.threads", "must be >= 0 (0 = torch's default)")


@dataclasses.dataclass(frozen=True)
class MonitorConfig:
    """``monitor:`` online speed and separation monitoring (ISO/TS 15066) of an executing
    motion from the tracked human: a speed override in [0, 1] at the controller rate
    (:mod:`hatraj.execution.monitor`; ``T_r``, ``T_s``, ``C``, ``Z`` and the joint limits are
    ``execution``'s)."""

    tracked: bool  # the human's directed speed from the tracked capsules (False: worst case)
    velocity_filter_s: float  # s, time constant of the low-pass on the tracked velocities
    stop_override: float  # below this the robot brakes to a protective stop
    resume_override: float  # a stopped robot resumes once the separation allows this much
    resume_rate: float  # 1/s, the override's largest rise per second
    plan_margin: float  # m, a monitored cell plans around every capsule grown by this
    lookahead_s: float  # s, the override allowed this far along the path bounds the current
    retreat: bool  # a robot point moving away from a person it does not touch is not bound
    human_acceleration: bool  # the braking envelope predicts the tracked approach acceleration
    stopping: str  # limits | fixed: T_s the override's fall to 0 now, or execution.stopping_time

    def check(self, name: str) -> None:
        _require(self.velocity_filter_s >= 0, f"{name}.velocity_filter_s", "must be >= 0 (s)")
        _require(
            0 <= self.stop_override < self.resume_override <= 1,
            f"{name}.stop_override",
            f"and {name}.resume_override must satisfy 0 <= stop_override < resume_override <= 1",
        )
        _require(self.resume_rate > 0, f"{name}.resume_rate", "must be > 0 (1/s)")
        _require(self.plan_margin >= 0, f"{name}.plan_margin", "must be >= 0 (m)")
        _require(self.lookahead_s >= 0, f"{name}.lookahead_s", "must be >= 0 (s)")
        _require(
            self.stopping in ("limits", "fixed"), f"{name}.stopping", "must be limits or fixed"
        )


@dataclasses.dataclass(frozen=True)
class FollowConfig:
    """``follow:`` closed-loop replanning for a moving human (``planner.replan.replan``,
    ``hatraj follow``, the ``follow`` stage)."""

    rate_hz: float  # replans per second; each new motion takes over one period later
    deadline_ms: float  # each replan's planner deadline
    rest_deadline_ms: float  # at rest with no plan, the deadline doubles per missed cycle to this
    first_candidates: int  # sampled in a replan when the warm start does not pass
    order: tuple[str, ...]  # a replan's steps while none passes (as planner.order)
    fallback_reserve_ms: float  # of the replan deadline kept for the fallback
    prediction_horizon_s: float  # the human's capsules swept at constant velocity over this
    prediction_samples: int  # capsule copies along the sweep (>= 2: now and the horizon)
    warm_timestep: int  # the previous plan noised to this timestep, one consistency step
    warm_candidates: int  # such candidates per replan (0: the shifted plan alone)
    blend_s: tuple[float, ...]  # cross-fade lengths tried, shortest first (C2 junction)
    brake_s: tuple[float, ...]  # stop along the executing path: durations tried
    keep_tolerance_m: float  # the previous plan is kept while it ends this close to the goal
    keep_tolerance_deg: float
    arrival_tolerance_m: float  # at rest at the goal: kept while the goal moves within this
    arrival_tolerance_deg: float
    escape_steps: tuple[float, ...]  # rad: straight ways out of a margin tried, shortest first
    escape_segments: int  # straight moves a way out may chain (each opening up)
    goal_choice: str  # nearest | manipulability: a replan's IK goal without a previous one
    anticipation: str  # none | minimum_jerk: replans aim at the reach's fitted end
    anticipation_window_s: float  # s of the goal's history fitted
    anticipation_rate_hz: float  # the history read at this rate
    anticipation_min_phase: float  # the fit is trusted from this phase of the reach on
    anticipation_residual_m: float  # and while its RMS residual is at most this (m)
    anticipation_min_speed: float  # m/s: a goal slower than this over the window is still
    anticipation_duration_s: tuple[float, float]  # s: the reach durations fitted
    settle_s: float  # simulated after the human's last keyframe (the time budget)
    n_scenes: int  # moving scenes of the follow stage
    seed: int  # their draw (disjoint from generate.seed's scenes)

    def check(self, name: str) -> None:
        _require(self.rate_hz > 0, f"{name}.rate_hz", "must be > 0 (Hz)")
        _require(self.deadline_ms > 0, f"{name}.deadline_ms", "must be > 0 (ms)")
        _require(
            self.rest_deadline_ms >= self.deadline_ms,
            f"{name}.rest_deadline_ms",
            f"must be >= {name}.deadline_ms (ms; equal: no growth)",
        )
        _require(self.first_candidates >= 1, f"{name}.first_candidates", "must be >= 1")
        _check_order(self.order, f"{name}.order")
        _require(self.fallback_reserve_ms >= 0, f"{name}.fallback_reserve_ms", "must be >= 0")
        _require(self.prediction_horizon_s >= 0, f"{name}.prediction_horizon_s", "must be >= 0")
        _require(self.prediction_samples >= 2, f"{name}.prediction_samples", "must be >= 2")
        _require(self.warm_timestep >= 0, f"{name}.warm_timestep", "must be >= 0")
        _require(self.warm_candidates >= 0, f"{name}.warm_candidates", "must be >= 0")
        for key in ("blend_s", "brake_s"):
            v = getattr(self, key)
            _require(
                len(v) >= 1 and all(x > 0 for x in v) and list(v) == sorted(v),
                f"{name}.{key}",
                "must list increasing durations > 0 (s)",
            )
        _require(self.keep_tolerance_m > 0, f"{name}.keep_tolerance_m", "must be > 0 (m)")
        _require(self.keep_tolerance_deg > 0, f"{name}.keep_tolerance_deg", "must be > 0")
        for key in ("m", "deg"):
            _require(
                getattr(self, f"arrival_tolerance_{key}")
                >= getattr(self, f"keep_tolerance_{key}"),
                f"{name}.arrival_tolerance_{key}",
                f"must be >= {name}.keep_tolerance_{key} (the hysteresis' upper edge)",
            )
        _require(
            len(self.escape_steps) >= 1 and all(x > 0 for x in self.escape_steps),
            f"{name}.escape_steps",
            "must list joint moves > 0 (rad)",
        )
        _require(self.escape_segments >= 1, f"{name}.escape_segments", "must be >= 1")
        _require(
            self.goal_choice in ("nearest", "manipulability"),
            f"{name}.goal_choice",
            "must be nearest or manipulability",
        )
        _require(
            self.anticipation in ("none", "minimum_jerk"),
            f"{name}.anticipation",
            "must be none or minimum_jerk",
        )
        for key, unit in (("anticipation_window_s", "s"), ("anticipation_rate_hz", "Hz")):
            _require(getattr(self, key) > 0, f"{name}.{key}", f"must be > 0 ({unit})")
        _require(
            0 <= self.anticipation_min_phase < 1,
            f"{name}.anticipation_min_phase",
            "must be in [0, 1)",
        )
        _require(
            self.anticipation_residual_m > 0, f"{name}.anticipation_residual_m", "must be > 0 (m)"
        )
        _require(
            self.anticipation_min_speed >= 0, f"{name}.anticipation_min_speed", "must be >= 0"
        )
        lo, hi = self.anticipation_duration_s
        _require(
            0 < lo < hi,
            f"{name}.anticipation_duration_s",
            "must be [low, high] with 0 < low < high (s)",
        )
        _require(self.settle_s > 0, f"{name}.settle_s", "must be > 0 (s)")
        _require(self.n_scenes >= 1, f"{name}.n_scenes", "must be >= 1")
