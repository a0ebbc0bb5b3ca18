"""The typed sections of the robot, its collision model, scenes and the data: ``robot``,
``collision``, ``scene``, ``families``, ``ik``, ``generate``, ``split``, ``moving``."""

from __future__ import annotations

import dataclasses

from hatraj.core.typed import _range, _require

__all__ = [
    "BOUNDARIES",
    "FAMILIES",
    "CollisionConfig",
    "FamiliesConfig",
    "GenerateConfig",
    "IKConfig",
    "MovingConfig",
    "ObservationConfig",
    "RobotConfig",
    "SceneConfig",
    "SplitConfig",
]


@dataclasses.dataclass(frozen=True)
class RobotConfig:
    """``robot:`` the UR5 with its F/T sensor and contact plate (metres)."""

    urdf: str  # file name inside example-robot-data's ur_description/urdf
    srdf: str  # file name inside ur_description/srdf (self-collision pairs)
    tool_length: float  # EE frame = tool0 translated this far along tool0's z (F/T + plate)
    tool_radius: float  # radius of the F/T sensor + plate cylinder (tool0 -> EE)
    tool_cover_face: float  # m the fast model's cover may reach in front of the plate face
    tool_cover_back: float  # m it may reach behind the flange face (z = 0 of tool0)
    tool_cover_rim: int  # capsules along each rim circle of the cover

    def check(self, name: str) -> None:
        _require(self.tool_length >= 0, f"{name}.tool_length", "must be >= 0")
        _require(self.tool_radius > 0, f"{name}.tool_radius", "must be > 0")
        for key in ("tool_cover_face", "tool_cover_back"):
            _require(getattr(self, key) > 0, f"{name}.{key}", "must be > 0 (m)")
        _require(self.tool_cover_rim >= 3, f"{name}.tool_cover_rim", "must be >= 3")


@dataclasses.dataclass(frozen=True)
class CollisionConfig:
    """``collision:`` validity checking and the differentiable constraint cost."""

    resolution: float  # max joint step (rad) between interpolated configurations
    clearance: float  # distance (m) a valid configuration keeps from obstacles/self/table
    cost_margin: float  # safety margin (m) of the guidance cost C(q): penalise d < margin
    self_weight: float  # weight of the self-collision term in C
    floor_weight: float  # weight of the table-penetration term in C
    capsules_per_link: int  # fast model: capsules fitted to each link's collision mesh
    capsule_padding: float  # m added to every fitted capsule's radius
    mesh_max_edge: float  # m, mesh triangles are subdivided to this edge length before fitting
    fit_cuts: tuple[float, ...]  # quantiles where a capsule's triangle group may be split
    exact_check: bool  # verdicts (dataset, strict check, start) on the real meshes (coal)
    margin_slack: float  # m a path leaving a start inside the clearance may close in by

    def check(self, name: str) -> None:
        _require(self.capsules_per_link >= 1, f"{name}.capsules_per_link", "must be >= 1")
        _require(self.capsule_padding >= 0, f"{name}.capsule_padding", "must be >= 0")
        _require(self.mesh_max_edge > 0, f"{name}.mesh_max_edge", "must be > 0 m")
        _require(
            len(self.fit_cuts) >= 1 and all(0 < c < 1 for c in self.fit_cuts),
            f"{name}.fit_cuts",
            "must be a non-empty list of quantiles in (0, 1)",
        )
        _require(
            0 <= self.margin_slack <= self.clearance,
            f"{name}.margin_slack",
            "must be in [0, collision.clearance] m",
        )
        _require(0 < self.resolution <= 0.5, f"{name}.resolution", "must be in (0, 0.5] rad")
        _require(self.clearance >= 0, f"{name}.clearance", "must be >= 0")
        _require(self.cost_margin >= 0, f"{name}.cost_margin", "must be >= 0")
        _require(self.self_weight >= 0, f"{name}.self_weight", "must be >= 0")
        _require(self.floor_weight >= 0, f"{name}.floor_weight", "must be >= 0")


@dataclasses.dataclass(frozen=True)
class SceneConfig:
    """``scene:`` the human-scene distribution (metres, degrees)."""

    torso_radius: float
    torso_distance: tuple[float, float]  # horizontal distance of torso bottom from base
    torso_azimuth_deg: tuple[float, float]  # azimuth of torso bottom around +x
    torso_bottom_height: tuple[float, float]
    torso_length: tuple[float, float]
    shoulder_offset_side: float  # shoulder distance to the side of the torso axis
    shoulder_offset_down: float  # shoulder distance below the torso top
    arm_types: tuple[tuple[float, float], ...]  # (upper arm, forearm) lengths per type
    upper_arm_radius: float
    forearm_radius: float
    shoulder_flexion_deg: tuple[float, float]
    shoulder_abduction_deg: tuple[float, float]
    elbow_flexion_deg: tuple[float, float]
    goal_offset: float  # goal distance from the hand toward the robot base axis
    extra_obstacles: int  # extra random capsules per scene
    extra_radius: tuple[float, float]
    extra_length: tuple[float, float]
    extra_distance: tuple[float, float]  # horizontal distance of extra capsule centres
    extra_height: tuple[float, float]  # height of extra capsule centres above the table
    max_start_tries: int  # rejection-sampling budget for a valid start configuration
    start_range_deg: float  # starts drawn uniform in +-this per joint (within the limits)
    near_start_fraction: float  # share of starts drawn close to something (0: all uniform)
    near_start_distance: tuple[float, float]  # m, on the meshes: how close (strictly valid)
    near_start_kinds: tuple[str, ...]  # what the start is close to, one drawn per scene

    def check(self, name: str) -> None:
        _require(self.torso_radius > 0, f"{name}.torso_radius", "must be > 0")
        for key in (
            "torso_distance",
            "torso_azimuth_deg",
            "torso_bottom_height",
            "torso_length",
            "shoulder_flexion_deg",
            "shoulder_abduction_deg",
            "elbow_flexion_deg",
            "extra_radius",
            "extra_length",
            "extra_distance",
            "extra_height",
        ):
            _range(getattr(self, key), f"{name}.{key}")
        _require(len(self.arm_types) >= 1, f"{name}.arm_types", "needs at least one type")
        for i, (u, f) in enumerate(self.arm_types):
            _require(u > 0 and f > 0, f"{name}.arm_types[{i}]", "lengths must be > 0")
        _require(self.upper_arm_radius > 0, f"{name}.upper_arm_radius", "must be > 0")
        _require(self.forearm_radius > 0, f"{name}.forearm_radius", "must be > 0")
        _require(self.goal_offset >= 0, f"{name}.goal_offset", "must be >= 0")
        _require(self.extra_obstacles >= 0, f"{name}.extra_obstacles", "must be >= 0")
        _require(self.extra_radius[0] > 0, f"{name}.extra_radius", "must be > 0")
        _require(self.max_start_tries >= 1, f"{name}.max_start_tries", "must be >= 1")
        _require(
            0 < self.start_range_deg <= 360,
            f"{name}.start_range_deg",
            "must be in (0, 360] (deg; starts are cut to the URDF's joint limits)",
        )
        _require(
            0.0 <= self.near_start_fraction <= 1.0,
            f"{name}.near_start_fraction",
            "must be in [0, 1] (0: every start uniform in the joint limits)",
        )
        _range(self.near_start_distance, f"{name}.near_start_distance")
        _require(
            self.near_start_distance[0] > 0,
            f"{name}.near_start_distance",
            "must be > 0 m (and above collision.clearance for the start to be valid)",
        )
        _require(
            len(self.near_start_kinds) >= 1
            and all(k in BOUNDARIES for k in self.near_start_kinds),
            f"{name}.near_start_kinds",
            f"must list some of {', '.join(BOUNDARIES)}",
        )


BOUNDARIES = ("table", "self", "human", "tool")  # what a configuration can be near


#: the shifted scene families (:mod:`hatraj.data.families` draws them)
FAMILIES = ("nominal", "wide", "seated", "clutter", "near_start")


@dataclasses.dataclass(frozen=True)
class FamiliesConfig:
    """``families:`` shifted scene families of the new-scene benchmark (``hatraj scenes
    --family``): ranges beyond the ``scene:`` ones the data is drawn from (metres,
    degrees); see :mod:`hatraj.data.families`."""

    wide_torso_distance: tuple[float, float]
    wide_torso_azimuth_deg: tuple[float, float]
    wide_shoulder_flexion_deg: tuple[float, float]
    wide_shoulder_abduction_deg: tuple[float, float]
    wide_elbow_flexion_deg: tuple[float, float]
    seated_torso_bottom_height: tuple[float, float]  # a seated person: pelvis below the top
    seated_torso_length: tuple[float, float]
    clutter_count: tuple[int, int]  # extra obstacles per scene (inclusive range)
    clutter_distance: tuple[float, float]  # horizontal distance of a shelf edge / post
    clutter_height: tuple[float, float]  # height of a shelf edge above the table
    shelf_length: tuple[float, float]
    shelf_radius: tuple[float, float]
    post_radius: tuple[float, float]
    post_height: tuple[float, float]
    second_person_distance: tuple[float, float]  # torso distance of a second person's arm
    near_distance: tuple[float, float]  # m: mesh distance of a near_start start
    near_kinds: tuple[str, ...]  # boundaries the near_start starts are near (in turn)
    max_draws_per_scene: int  # a family's draws end after this many per scene asked for

    def check(self, name: str) -> None:
        for f in dataclasses.fields(self):
            if f.name not in ("near_kinds", "max_draws_per_scene"):
                _range(getattr(self, f.name), f"{name}.{f.name}")
        _require(self.clutter_count[0] >= 1, f"{name}.clutter_count", "must be >= 1")
        _require(self.max_draws_per_scene >= 1, f"{name}.max_draws_per_scene", "must be >= 1")
        _require(self.near_distance[0] > 0, f"{name}.near_distance", "must be > 0 m")
        _require(
            len(self.near_kinds) >= 1 and set(self.near_kinds) <= set(BOUNDARIES),
            f"{name}.near_kinds",
            f"must list boundaries among {', '.join(BOUNDARIES)}",
        )


@dataclasses.dataclass(frozen=True)
class IKConfig:
    """``ik:`` damped least-squares IK (the paper's ``errorIK`` and DLS step)."""

    damping: float  # lambda in (J^T J + lambda I)^-1 J^T e
    attempts: int  # random restarts, solved together as one batch
    max_iters: int
    step_limit: float  # max |dq| (rad) per joint per iteration (keeps DLS steps local)
    position_tol: float  # m
    orientation_tol: float  # rad
    dedup_tol: float  # rad, max joint difference for two solutions to be the same
    retry_attempts: int  # restarts of a second batch when the first finds no valid solution
    retry_max_iters: int  # iterations per attempt of that batch

    def check(self, name: str) -> None:
        _require(self.damping > 0, f"{name}.damping", "must be > 0")
        _require(self.retry_attempts >= 0, f"{name}.retry_attempts", "must be >= 0")
        _require(self.retry_max_iters >= 1, f"{name}.retry_max_iters", "must be >= 1")
        _require(self.attempts >= 1, f"{name}.attempts", "must be >= 1")
        _require(self.max_iters >= 1, f"{name}.max_iters", "must be >= 1")
        _require(self.step_limit > 0, f"{name}.step_limit", "must be > 0")
        _require(self.position_tol > 0, f"{name}.position_tol", "must be > 0")
        _require(self.orientation_tol > 0, f"{name}.orientation_tol", "must be > 0")
        _require(self.dedup_tol > 0, f"{name}.dedup_tol", "must be > 0")


@dataclasses.dataclass(frozen=True)
class GenerateConfig:
    """``generate:`` the RRT/RRT* dataset (paper section II-A)."""

    n_scenes: int  # scenes attempted; a scene yields at most one trajectory
    shard_size: int  # scenes per shard file (the unit of resumption and parallelism)
    seed: int
    workers: int  # processes; 0 = all cores
    rrt_fraction: float  # share of scenes planned with RRT (rest RRT*), paper 0.2
    horizon: int  # T waypoints after resampling
    plan_reversed: bool  # grow the tree from the goal (next to the human) to the start
    rrt_range: float  # RRT extension length (rad, Euclidean in joint space); 0 = OMPL default
    rrtstar_range: float  # RRT* extension length (rad); 0 = OMPL default
    goal_bias: float
    search_range_deg: float  # the data planner's joint box +-this (deg, within the limits)
    rrt_max_iterations: int  # RRT gives up after this many iterations
    rrtstar_iterations: int  # RRT* deterministic budget (iterations)
    shortcut: bool  # OMPL PathSimplifier.reduceVertices (random shortcuts) on the raw path
    smooth_bspline: bool  # OMPL PathSimplifier.smoothBSpline (checked)
    resample: str  # keep_vertices (a valid path stays valid) | uniform (arc length)
    backend: str  # local (process pool) | ray (tasks on the cluster at RAY_ADDRESS)
    max_retries: int  # ray: a shard whose worker dies is rerun this many times

    def check(self, name: str) -> None:
        _require(self.backend in ("local", "ray"), f"{name}.backend", "must be 'local' or 'ray'")
        _require(self.max_retries >= 0, f"{name}.max_retries", "must be >= 0")
        _require(
            self.resample in ("keep_vertices", "uniform"),
            f"{name}.resample",
            "must be 'keep_vertices' or 'uniform'",
        )
        _require(self.n_scenes >= 1, f"{name}.n_scenes", "must be >= 1")
        _require(self.shard_size >= 1, f"{name}.shard_size", "must be >= 1")
        _require(self.workers >= 0, f"{name}.workers", "must be >= 0 (0 = all cores)")
        _require(0 <= self.rrt_fraction <= 1, f"{name}.rrt_fraction", "must be in [0, 1]")
        _require(self.horizon >= 4, f"{name}.horizon", "must be >= 4 (jerk needs 4 points)")
        _require(self.rrt_range >= 0, f"{name}.rrt_range", "must be >= 0")
        _require(self.rrtstar_range >= 0, f"{name}.rrtstar_range", "must be >= 0")
        _require(0 <= self.goal_bias <= 1, f"{name}.goal_bias", "must be in [0, 1]")
        _require(
            0 < self.search_range_deg <= 360,
            f"{name}.search_range_deg",
            "must be in (0, 360] (deg; the box is cut to the URDF's joint limits)",
        )
        _require(self.rrt_max_iterations >= 1, f"{name}.rrt_max_iterations", "must be >= 1")
        _require(self.rrtstar_iterations >= 1, f"{name}.rrtstar_iterations", "must be >= 1")


@dataclasses.dataclass(frozen=True)
class SplitConfig:
    """``split:`` scene-disjoint train/val/test counts (paper 42,000 / 5,000 / 500)."""

    train: int
    val: int
    test: int
    seed: int

    def check(self, name: str) -> None:
        for key in ("train", "val", "test"):
            _require(getattr(self, key) >= 0, f"{name}.{key}", "must be >= 0")


@dataclasses.dataclass(frozen=True)
class MovingConfig:
    """``moving:`` moving humans (``hatraj scenes --moving``, the ``follow`` stage): the
    torso fixed, the arm reaching from a rest posture to the handover posture of ``scene:``
    along a straight minimum-jerk hand path (metres, degrees, seconds)."""

    rest_shoulder_flexion_deg: tuple[float, float]  # the rest posture before the reach
    rest_shoulder_abduction_deg: tuple[float, float]
    rest_elbow_flexion_deg: tuple[float, float]
    peak_hand_speed: tuple[float, float]  # m/s; minimum jerk: peak = 1.875 L / duration
    onset_s: tuple[float, float]  # s the human holds the rest posture before reaching
    keyframes: int  # keyframes of the reach (the onset adds one)
    arm_fit_tol: float  # m: a keyframe whose arm cannot put the hand on the line is redrawn
    max_tries: int  # draws per moving scene before giving up

    def check(self, name: str) -> None:
        for key in (
            "rest_shoulder_flexion_deg",
            "rest_shoulder_abduction_deg",
            "rest_elbow_flexion_deg",
            "onset_s",
        ):
            _range(getattr(self, key), f"{name}.{key}", lo=0.0)
        _range(self.peak_hand_speed, f"{name}.peak_hand_speed", lo=1e-3)
        _require(self.keyframes >= 2, f"{name}.keyframes", "must be >= 2")
        _require(self.arm_fit_tol > 0, f"{name}.arm_fit_tol", "must be > 0 (m)")
        _require(self.max_tries >= 1, f"{name}.max_tries", "must be >= 1")


@dataclasses.dataclass(frozen=True)
class MotionsConfig:
    """``motions:`` human motions beyond the straight reach of ``moving:`` (``hatraj scenes
    --moving --motion FAMILY``, :mod:`hatraj.data.motion_families`; metres, seconds)."""

    keyframe_hz: float  # keyframes per second of a family's motion
    offset_m: tuple[float, float]  # retarget / correct: the first reach's hand this far off
    retarget_phase: tuple[float, float]  # retarget: redirected at this phase of it
    hold_s: tuple[float, float]  # correct / withdraw / twice: holds this long
    sway_m: tuple[float, float]  # sway: the hand's amplitude (m)
    sway_hz: tuple[float, float]  # sway: its frequency
    sway_s: float  # sway: for this long after the reach
    step_m: tuple[float, float]  # step: the person's step toward the robot
    step_s: tuple[float, float]  # step: its duration
    step_phase: tuple[float, float]  # step: it starts at this phase of the reach

    def check(self, name: str) -> None:
        _require(self.keyframe_hz > 0, f"{name}.keyframe_hz", "must be > 0 (Hz)")
        _require(self.sway_s >= 0, f"{name}.sway_s", "must be >= 0 (s)")
        _range(self.retarget_phase, f"{name}.retarget_phase", lo=0.0)
        _range(self.step_phase, f"{name}.step_phase", lo=0.0)
        _require(self.retarget_phase[1] <= 1.0, f"{name}.retarget_phase", "must be <= 1")
        for key in ("offset_m", "hold_s", "sway_m", "step_m"):
            _range(getattr(self, key), f"{name}.{key}", lo=0.0)
        _range(self.sway_hz, f"{name}.sway_hz", lo=1e-3)
        _range(self.step_s, f"{name}.step_s", lo=1e-3)


@dataclasses.dataclass(frozen=True)
class ObservationConfig:
    """``observation:`` the body tracker between the true human and the planner
    (``hatraj follow --observe``, :mod:`hatraj.data.observer`)."""

    rate_hz: float  # frames per second
    latency_s: float  # s from a frame's capture to its delivery
    noise_m: float  # m, keypoint position noise (std per axis)
    dropout: float  # probability that a frame never arrives
    occluded_capsules: tuple[str, ...]  # capsules whose keypoints the occlusion spans hide
    occlusion_spans: tuple[tuple[float, float], ...]  # [start, end] s of each occlusion
    filter: str  # kalman (constant velocity, predicted to the planner's instant) | none
    process_accel: float  # m/s^2, the constant-velocity model's acceleration noise
    inflate_sigma: float  # capsules grown by this many position stds (the Z_d term)
    stale_s: float  # s without a new frame after which the robot brakes
    seed: int

    def check(self, name: str) -> None:
        _require(self.rate_hz > 0, f"{name}.rate_hz", "must be > 0 (Hz)")
        for key in ("latency_s", "noise_m", "process_accel", "inflate_sigma"):
            _require(getattr(self, key) >= 0, f"{name}.{key}", "must be >= 0")
        _require(0 <= self.dropout < 1, f"{name}.dropout", "must be in [0, 1)")
        _require(self.filter in ("kalman", "none"), f"{name}.filter", "must be kalman or none")
        _require(self.stale_s > 0, f"{name}.stale_s", "must be > 0 (s)")
        for a, b in self.occlusion_spans:
            _require(a <= b, f"{name}.occlusion_spans", f"must be [start, end], got {[a, b]}")
