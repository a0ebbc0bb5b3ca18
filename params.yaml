# hatraj parameters: one section per component. Every number the pipeline uses is here;
# `dvc exp run -S section.key=value` overrides any of them. Units: m, rad (deg where named).
# This default profile is small enough for `make repro` on a 2-core CPU; the paper-scale
# profile with the same keys is configs/paper.yaml.

robot:
  urdf: ur5_robot.urdf          # from the example-robot-data wheel (never copied here)
  srdf: ur5.srdf
  tool_length: 0.05             # F/T sensor + contact plate along tool0 z: EE frame offset
  tool_radius: 0.04             # F/T sensor + plate: a cylinder of this radius and tool_length
  tool_cover_face: 0.004        # fast model: a capsule cover of that cylinder reaching at most
  tool_cover_back: 0.006        #   this far in front of the plate / behind the flange (m)
  tool_cover_rim: 6             #   with this many capsules along each rim (15 in all)

collision:
  resolution: 0.05              # rad per joint between interpolated configurations
  clearance: 0.01               # m kept from obstacles, other links and the table: "valid"
  cost_margin: 0.05             # m, guidance cost C(q) penalises distances below this
  self_weight: 1.0
  floor_weight: 1.0
  capsules_per_link: 4          # fast model: capsules fitted to each link's collision mesh
  capsule_padding: 0.0          # m on every fitted capsule (they enclose the mesh exactly)
  mesh_max_edge: 0.01           # m, triangles subdivided to this before fitting
  fit_cuts: [0.2, 0.35, 0.5, 0.65, 0.8]  # quantiles where a link's triangles may be split
  exact_check: true             # verdicts on the real meshes (coal), capsules as pre-filter
  margin_slack: 0.0005          # m: a path out of a start inside the clearance (near the
                                #   table, itself, a person) may close in by at most this
                                #   while in the margin (its mesh distance must not decrease)

scene:
  torso_radius: 0.15
  torso_distance: [0.55, 0.85]      # horizontal distance of the torso bottom from the base
  torso_azimuth_deg: [-60.0, 60.0]  # around +x
  torso_bottom_height: [-0.10, 0.10]
  torso_length: [0.45, 0.60]
  shoulder_offset_side: 0.18
  shoulder_offset_down: 0.05
  arm_types: [[0.26, 0.24], [0.30, 0.27], [0.34, 0.30]]   # (upper arm, forearm) lengths
  upper_arm_radius: 0.05
  forearm_radius: 0.045
  shoulder_flexion_deg: [0.0, 60.0]
  shoulder_abduction_deg: [0.0, 30.0]
  elbow_flexion_deg: [30.0, 100.0]
  goal_offset: 0.10                 # goal: this far from the hand toward the base axis
  extra_obstacles: 0                # extra random capsules per scene
  extra_radius: [0.03, 0.08]
  extra_length: [0.10, 0.40]
  extra_distance: [0.35, 0.90]
  extra_height: [0.10, 0.80]       # centre height above the table
  max_start_tries: 1000
  start_range_deg: 180.0           # starts drawn uniform in +-this per joint (cut to the
                                    #   URDF's joint limits: ur5_robot.urdf +-360, elbow +-180)
  near_start_fraction: 0.0         # share of starts drawn close to something (data lever,
                                    #   reports/levers/near_starts.md); 0 = uniform (paper)
  near_start_distance: [0.011, 0.03]  # m on the meshes (above collision.clearance: valid)
  near_start_kinds: [table, self, human, tool]  # one drawn per such start

families:                       # shifted scene families of the new-scene benchmark, beyond the
                                #   scene: ranges the data is drawn from (hatraj scenes --family;
                                #   src/hatraj/data/families.py, docs/evaluation.md)
  wide_torso_distance: [0.45, 1.0]            # wide: the person anywhere around the table
  wide_torso_azimuth_deg: [-100.0, 100.0]
  wide_shoulder_flexion_deg: [-20.0, 100.0]
  wide_shoulder_abduction_deg: [0.0, 60.0]
  wide_elbow_flexion_deg: [10.0, 140.0]
  seated_torso_bottom_height: [-0.45, -0.25]  # seated: the pelvis below the table top
  seated_torso_length: [0.50, 0.65]
  clutter_count: [1, 3]         # clutter: 1-3 of a shelf edge, a post, a second person's arm
  clutter_distance: [0.35, 0.85]
  clutter_height: [0.15, 0.75]
  shelf_length: [0.40, 0.80]
  shelf_radius: [0.015, 0.04]
  post_radius: [0.03, 0.06]
  post_height: [0.40, 0.90]
  second_person_distance: [0.75, 1.10]
  near_distance: [0.002, 0.012] # near_start: the start this close (m, on the meshes) to
  near_kinds: [table, self, human, tool]  #   each of these in turn
  max_draws_per_scene: 40        # draws per scene asked for before a family's draw gives up
                                #   (seated keeps ~1 in 10: its goals are often out of reach)

ik:
  damping: 0.001                # lambda of the damped least-squares step
  attempts: 32                  # random restarts, solved as one batch
  max_iters: 150                # per attempt (compiled: ~3 ms a goal; 50 would lose 1 % of
                                #   random FK goals, reports/ik_iterations.md)
  step_limit: 0.5               # rad per joint per iteration
  position_tol: 1.0e-4          # m
  orientation_tol: 1.0e-3       # rad
  dedup_tol: 0.01               # rad
  retry_attempts: 96            # a second batch, only when the first finds no valid solution
  retry_max_iters: 400          #   (slowly converging goals; reports/ik_reach.md)

generate:
  n_scenes: 4000                # scenes attempted (paper: enough for 51,000 trajectories)
  shard_size: 50                # scenes per shard file: unit of parallelism and resumption
  seed: 2026
  workers: 0                    # processes; 0 = all cores
  rrt_fraction: 0.2             # RRT : RRT* = 2 : 8 (paper)
  horizon: 64                   # T waypoints
  plan_reversed: true           # grow the tree from the goal (next to the human) to the start
  rrt_range: 3.0                # rad (Euclidean joint space); 0 = OMPL default (0.2 x extent)
  rrtstar_range: 6.0
  goal_bias: 0.3
  search_range_deg: 180.0       # the data planner's joint box (+-deg, cut to the joint limits):
                                #   the paths stay in it; the verdict's limits are the URDF's
  rrt_max_iterations: 3000      # RRT gives up after this many iterations
  rrtstar_iterations: 300       # RRT* deterministic budget (iterations, not wall time)
  shortcut: false               # OMPL PathSimplifier.reduceVertices on the raw path
  smooth_bspline: false         # OMPL PathSimplifier.smoothBSpline (each change checked)
  resample: keep_vertices       # keep the planner's vertices (valid stays valid) | uniform
  backend: local                # local (process pool) | ray (cluster at RAY_ADDRESS, README)
  max_retries: 3                # ray: a shard whose worker dies is rerun up to this often

split:
  train: 1000                   # paper: 42,000
  val: 150                      # paper: 5,000
  test: 50                      # paper: 500
  seed: 7

model:
  base_width: 32                # temporal U-Net channels at the first level
  dim_mults: [1, 2, 4]          # per level (horizon must be divisible by 2^(levels-1))
  kernel_size: 5
  groups: 8
  emb_dim: 128                  # timestep + condition embedding
  obstacle_dim: 64              # PointNet capsule feature (paper: 64)
  condition_q_goal: true        # IK goal configuration in the condition (paper: false)

diffusion:
  steps: 200                    # K (paper: 200)
  schedule: linear              # linear | cosine. Linear 1e-4..0.03 ends at alpha_bar_K ~ 0.05:
                                # the paper's alpha_bar-weighted lossCD and x0 = (x - ..)/sqrt(ab)
                                # degenerate where alpha_bar_K ~ 0 (cosine), see README
  beta_start: 1.0e-4            # linear only
  beta_end: 0.03                # linear only
  cosine_s: 0.008
  parameterization: residual    # residual: deviation from the IK joint line | absolute (paper)
  inpaint_goal: true            # last waypoint = IK goal, imposed like q_start (paper: false)
  norm_eps: 1.0e-3              # smallest std of a normalized feature

jerk:
  lambda_jerk: 1.0e-4           # weight of L_jerk for the `jerk` variants (rad^2/s^6 units);
                                #   1e-4: teacher -25 % jerk at +5 % MSE, 1e-5 no effect,
                                #   1e-3 MSE +59 % (reports/jerk_weight.md);
                                #   paper: 1e-9 with modes 0 (reports/jerk_claim.md)
  dt: 0.04                      # s between waypoints (paper: 40 ms)
  time_gain: 1.0                # w_time = 1 + gain * (t/(T-4))^power
  time_power: 1.0
  manip_gain: 1.0               # w_manip = 1 + gain * exp(-m / scale)
  manip_scale: 0.05
  joint_floor: 0.05             # m/rad added to Jacobian column norms
  alpha_bar_weighting: true     # weight each sample's jerk by alpha_bar_k ** alpha_bar_power
  alpha_bar_power: 4.0          #   4: only the clean steps teach smoothness; 1 triples the
                                #   teacher's jerk and hurts its MSE (reports/jerk_weight.md)
  modes: 4                      # jerk of the estimate's lowest sine modes, what the planner's
                                #   smoothing keeps (= smoothing.modes); 0 = raw (paper)

guidance:
  scale: 0.5                    # eta at the cleanest step (normalized units); 0 = off
  power: 2.0                    # eta_k = scale * (1 - k/K)^power
  max_grad_norm: 1.0            # clip of grad C per trajectory (normalized units)
  last_steps: -1                # guide only the last this many sampler steps; -1 = all (paper)
  metric: euclidean             # gradient metric: euclidean (paper) | velocity | acceleration

trainer:                        # the Lightning Trainer of train and distill
  accelerator: auto             # auto | cpu | gpu
  devices: 1                    # processes per node; > 1 with strategy ddp = data parallel
  num_nodes: 1
  strategy: auto                # auto (one process) | ddp | ddp_spawn (see README)
  precision: 32-true
  num_workers: 0                # data-loader workers per process
  log_every_n_steps: 10

train:
  seed: 42
  batch_size: 64
  max_epochs: 120               # ~1,900 optimiser steps: 15x smoother selections than 60
                                #   at the same success (reports/learning_curve.md)
  max_steps: -1
  lr: 2.0e-4
  weight_decay: 0.0
  grad_clip: 1.0

distill:
  seed: 43
  interval: 10                  # n: teacher jump k + n -> k (0 <= k < k + n <= K)
  ema_decay: 0.95               # EMA target theta^- (updated after every optimizer step)
  batch_size: 64
  max_epochs: 40
  max_steps: -1
  lr: 1.0e-4
  grad_clip: 1.0
  sample_timesteps: [199]       # Algorithm 2 with M = 1 (0-based: 199 = K); the paper's M = 4:
                                #   [199, 132, 66, 0]: the same success, refined more, slower
                                #   (reports/ablation.md)

consistency_guidance:
  scale: 0.0                    # eta on the clean estimate at each few-step timestep; 0 = off:
                                #   2/3 of the call, no scene's outcome changed (paper: 0.5,
                                #   reports/ablation.md)
  power: 0.0                    # eta_m = scale * (1 - k_m/K)^power
  max_grad_norm: 1.0
  last_steps: 1                 # guide only the last this many sampler steps; -1 = all (paper)
  metric: euclidean             # gradient metric: euclidean (paper) | velocity | acceleration

smoothing:                      # low-pass projection of every sampled candidate
  modes: 4                      # sine modes kept of its deviation from its end-to-end joint line;
                                # 0 = off (the paper). Ends kept exactly
  in_sampler: false             # also at every sampler step (guidance acts on the smooth path)

refine:                         # trajectory optimisation of the sampled candidates
  enabled: true                 # false = the paper's planner (sampling + guidance only)
  candidates: 16                # lowest-cost candidates per scene that are refined (-1 = all)
  iterations: 30                # L-BFGS iterations on the interior waypoints (ends fixed)
  lr: 1.0                       # L-BFGS initial step (strong-Wolfe line search)
  smooth_weight: 0.1            # sum of squared second differences (rad^2) vs C (m^2);
                                #   0.01 leaves kinks of 1e5-1e6 rad^2/s^6 (reports/refine_basis.md)
  jerk_weight: 0.0              # sum of squared third differences (rad^2, jerk * dt^3) vs C
  upsample: 2                   # cost on every segment at this many sub-steps
  modes: 8                      # 0: the interior waypoints are the variables; K > 0: a
                                #   correction in the lowest K sine modes (smooth by design;
                                #   8: both students 100 % strict, refined paths 5-10x
                                #   smoother than 0; reports/refine_basis.md)

evaluate:
  n_candidates: 150             # per scene per learned method (paper: 150)
  test_scenes: -1               # consistency rows and baselines; -1 = all test scenes
  diffusion_scenes: 2           # 200-step diffusion rows (~3 min a scene on a 2-core CPU, 150
                                #   guided candidates: Table I's time and a check that the
                                #   teacher plans; its jerk claim on 20 scenes:
                                #   benchmarks/jerk_claim.py); -1 = all (configs/paper.yaml)
  position_tol: 0.05            # m (paper: 5 cm)
  orientation_tol_deg: 10.0     # deg (paper: 10 deg)
  seed: 0
  warmup: 1                     # untimed warm-up calls per learned method
  diffusion_warmup: 0           # of the 200-step teachers (0: the consistency rows' warm-up of
                                #   the same planner warms every shared part)
  exec_jerk_candidates: 8       # per scene: this many candidates and strictly valid ones timed
                                #   by the time law (jerk claim at executable timing); 0 = off
  baselines: [ik_line, ik_line_refined, rrtconnect, rrtstar]
  rrtconnect_iterations: 5000
  device: auto
  precision: 32-true            # sampler network: 32-true | bf16-mixed (autocast; CPUs with
                                #   AVX512-BF16 / AMX, GPUs)
  figures: true
  success_at: [1, 10, 50, 150]   # strict success also with only the first n candidates
  shifted_families: [nominal, wide, seated, clutter, near_start]   # new-scene families (families:),
                                #   each planned learned alone, RRTConnect alone and by default,
                                #   judged on the meshes (metrics.json: shifted.<family>.*)
  shifted_scenes: 20             # per family (0: none; benchmarks/shifted_scenes.py: 100, fresh seeds)
  shifted_seed: 20261218        # the families' draw (never generate.seed)

correction:                     # the anytime call's `correct` step (planner.order): the candidates
                                #   that failed pushed out of the margin, a few descent steps on
                                #   relu(margin - d)^2 of the compiled capsule distances at the
                                #   waypoints within it (ends fixed); the copies join the others
  steps: 10                     # at most (fewer when no waypoint is within the margin)
  step_rad: 0.02                # rad: a candidate's largest joint move per step
  margin: 0.02                  # m: collision.clearance + 1 cm
  spread: 2                     # passes of a (1, 2, 1) / 4 filter spreading each push onto the
                                #   neighbouring waypoints (0: a dent, its segments still graze)
  candidates: 3                 # at most this many of the failed candidates, the least colliding
                                #   first (summed hinge over the waypoints); -1 = all (default
                                #   call p95 -30 to -90 ms, reports/levers/shifted_61218_*.md)

viewer:                         # interactive 3-D viewer: hatraj show --html, reports/viewer/
  scenes: 2                     # test scenes evaluate writes a viewer for (every method in each)
  mesh_cell: 0.01               # m: visual meshes simplified by vertex clustering to this cell
  capsule_segments: 16          # facets around each drawn capsule

execution:                      # time law: the selected path re-timed to run on the robot
  velocity_limits: [3.15, 3.15, 3.15, 3.2, 3.2, 3.2]   # rad/s (UR5 URDF)
  acceleration_limits: [15.0, 15.0, 15.0, 15.0, 15.0, 15.0]  # rad/s^2 (cuRobo's UR5e;
                                #   UR's movej default 1.4)
  jerk_limits: [500.0, 500.0, 500.0, 500.0, 500.0, 500.0]    # rad/s^3 (cuRobo's UR5e)
  rate_hz: 125.0                # controller rate: 125 (CB3 servoj, 8 ms) | 500 (e-Series)
  gridpoints: 100               # TOPP-RA discretization of the path
  jerk_filter: true             # TOPP-RA's path profile averaged over max(2 a / j) s (60 ms):
                                #   continuous acceleration, the jerk limit at 1.1x TOPP-RA's time;
                                #   false: its acceleration steps only stretched (about 2x slower)
  acceleration_scaling: 0.5     # of the acceleration and jerk limits the time law may use; the
                                #   rest is the online layer's (blends, brakes, the monitor)
  human_speed: 2.0              # m/s (ISO 13855 hand speed)
  reaction_time: 0.1            # s, T_r (ISO/TS 15066 speed and separation monitoring)
  stopping_time: 0.3            # s, T_s
  intrusion: 0.0                # m, C
  uncertainty: 0.02             # m, Z_d + Z_r
  collaborative_speed: 0.25     # m/s toward the human always allowed (ISO 10218 reduced
                                #   speed); 0 = the strict SSM bound (a handover then stalls)
  separation: true              # the SSM bound as a state-dependent velocity constraint
  servoj_lookahead: 0.1         # s (URScript servoj, 0.03-0.2)
  servoj_gain: 300              # (URScript servoj, 100-2000)
  sim_kp: 10000.0               # N m/rad: MuJoCo joint servo (simulated execution, an
  sim_kv: 300.0                 #   independent check): kp (q_ref - q) + kv (v_ref - dq)
  sim_timestep: 0.001           # s, physics step

planner:                        # the product's call (hatraj plan, Planner.plan): anytime search
  deadline_ms: 500.0            # a call returns within this (+ one bounded step); 0 = none
  first_candidates: 8           # sampled and checked first; the rest of n only if none passes
  round_size: 48                # more_candidates samples the rest this many a scene per network
                                #   call, checked before the next (a scene stops at a pass; the
                                #   deadline tested between calls); 0 = all in one call
  order: [other_goals, correct, fallback, more_candidates, refine]  # then, while none
                                #   passes, in turn (other_goals first: the same successes,
                                #   p95 -20 to -70 ms, reports/levers/goal_alternatives.md;
                                #   escape: reports/levers/escape_step.md)
  fallback: rrtconnect          # none | rrtconnect: OMPL within the deadline when nothing passes
  fallback_reserve_ms: 250.0    # of the deadline kept for the fallback: earlier stages stop
  fallback_modes: [4, 8, 16]    # the fallback path low-passed to these sine modes, then as is
  fallback_range: 3.0           # rad, RRTConnect's extension length (~ OMPL's default in the
                                #   +-pi box, 3.08); 0 = OMPL's default, 0.2 x the box's
                                #   diagonal: 5.8 rad in ur5_robot.urdf's limits, where
                                #   RRTConnect took 30-60 % longer (reports/levers/urdf_limits.md)
  refine_patience: 3            # refinement stops after this many iterations without a better
  refine_min_improvement: 0.01  #   cost (this relative decrease), as cuRobo's L-BFGS does
  threads: 0                    # torch CPU threads of the network; 0 = torch's default; 1 on a
                                #   loaded machine (docs/planner.md: 2 threads stall there)
  line_candidate: true          # the straight joint line start -> IK goal checked with the
                                #   first batch (the smoothest: chosen wherever it is valid;
                                #   false = the learned prior alone, reports/prior_ablation.md)
  line_first: true              # the line checked (and timed) before any sampling: where it
                                #   passes, the plan the first batch would give without the
                                #   network call (benchmarks/shifted_scenes.py)
  escape_steps: [0.05, 0.1, 0.2, 0.4]  # rad (largest joint move): straight moves tried out of
                                #   a start inside the clearance margin before the fallback
  escape_directions: 16         #   plans (the cost's descent first, then this many random)
  goal_alternatives: 3          # the IK's next distinct solutions (by manipulability) the call
                                #   may aim at when the best one's candidates fail: the
                                #   other_goals step samples a first batch toward each, the
                                #   fallback plans to the set; 0 = the best goal only (paper)
  goal_alternatives_first: 1    # of those, sampled in other_goals' first network call (its
                                #   line checked first); the others in a second only where it
                                #   fails (0: all in one call; 1: the calls reaching it 15-24 ms
                                #   faster, reports/levers/goal_alternatives_first.md)
  goal_turns: true              # the fallback's goal set also holds each goal with one joint
                                #   turned a full circle within the URDF's limits, where that
                                #   is the shorter way round from the start (the same pose: a
                                #   start at 3.1 rad turns on past pi;
                                #   reports/levers/urdf_limits.md); false: the goals alone
  turned_goal: first            # none | first | last: other_goals also aims at the goal turned
                                #   nearest the start (each joint the shorter way round)

monitor:                        # online speed and separation monitoring (ISO/TS 15066) of an
                                #   executing motion: a speed override in [0, 1] per controller
                                #   tick (hatraj.execution.monitor; T_r, T_s, C, Z: execution)
  tracked: true                 # the human's speed toward the robot from the tracked capsules;
                                #   false = execution.human_speed always (ISO 13855 worst case)
  velocity_filter_s: 0.05       # s: low-pass time constant of the tracked capsules' velocity
  stop_override: 0.0            # at most this allowed: a protective stop (0: the separation is
                                #   below S_p at standstill; a higher one stalls slow pass-bys)
  resume_override: 0.02         # a stopped robot resumes once the separation allows this much
  resume_rate: 2.0              # 1/s: the override's largest rise (falls: the joint limits)
  plan_margin: 0.015            # m: a monitored cell (hatraj follow --monitor) plans around
                                #   every capsule grown by this, so a path keeps C + Z
                                #   (execution.intrusion + uncertainty) from a still person:
                                #   inside it the monitor stops (0: paths 1 cm off stall; 0.01:
                                #   no slack, a path at exactly C + Z creeps to a stop)
  lookahead_s: 0.1              # s: the override allowed this far along the path (at the
                                #   current override) bounds the current one: it cannot fall at once
  retreat: true                 # a robot point moving away from a person it does not touch
                                #   faster than the person approaches is not bound by that pair
                                #   (false: ISO/TS 15066 read strictly, a robot stopped within
                                #   C + Z of a person never moves again)
  human_acceleration: true      # the braking envelope predicts a tracked person speeding up
                                #   toward the robot (up to execution.human_speed); false: at
                                #   the tracked speed
  stopping: limits              # T_s of S_p: limits: the time the override needs to fall to 0
                                #   from its value now within the joint limits at the path
                                #   state (ISO/TS 15066's robot stopping time, state-dependent:
                                #   tens of ms while crawling), at most execution.stopping_time
                                #   | fixed: execution.stopping_time at every speed

moving:                         # moving humans (hatraj scenes --moving, the follow stage)
  rest_shoulder_flexion_deg: [0.0, 10.0]    # the arm's rest posture before the reach
  rest_shoulder_abduction_deg: [5.0, 15.0]
  rest_elbow_flexion_deg: [5.0, 25.0]
  peak_hand_speed: [0.5, 2.0]   # m/s; a minimum-jerk reach of length L lasts 1.875 L / peak
  onset_s: [0.0, 0.3]           # s at rest before the reach starts
  keyframes: 21                 # of the reach (+ 1 at t = 0 when the onset is > 0)
  arm_fit_tol: 0.001            # m: the arm must put the hand on the straight path this well
  max_tries: 200                # draws per moving scene before giving up

motions:                        # human motions beyond the straight reach (hatraj scenes --moving
                                #   --motion FAMILY; hatraj.data.motion_families): benchmark
                                #   families the anticipation was not fitted to
  keyframe_hz: 30.0             # keyframes per second of a family's motion
  offset_m: [0.08, 0.15]        # retarget / correct: the first reach's hand this far off
  retarget_phase: [0.3, 0.7]    # retarget: redirected at this phase of the first reach
  hold_s: [0.3, 1.0]            # correct / withdraw / twice: holds this long
  sway_m: [0.01, 0.02]          # sway: the held-out hand's amplitude
  sway_hz: [0.3, 1.0]           # sway: its frequency
  sway_s: 3.0                   # sway: for this long after the reach
  step_m: [0.08, 0.15]          # step: the person steps this far toward the robot
  step_s: [0.5, 1.0]            #   over this long,
  step_phase: [0.0, 0.6]        #   starting at this phase of the reach

observation:                    # the body tracker between the true human and the planner
                                #   (hatraj follow --observe; hatraj.data.observer); contacts
                                #   and success are judged against the true human
  rate_hz: 30.0                 # frames per second
  latency_s: 0.1                # s from a frame's capture to its delivery
  noise_m: 0.02                 # keypoint position noise, std per axis
  dropout: 0.05                 # probability that a frame never arrives
  occluded_capsules: [forearm]  # the occlusion spans hide these capsules' keypoints
  occlusion_spans: []           # [[start, end], ...] s
  filter: kalman                # kalman: constant velocity, predicted to the planner's
                                #   instant | none: the latest frame as it is
  process_accel: 1.0            # m/s^2: the constant-velocity model's acceleration noise
  inflate_sigma: 0.0            # capsules grown by this many position stds (Z_d); 0: the
                                #   estimate as it is (2 grew a hand past its goal 10 cm away:
                                #   no handover, benchmarks/observed_follow.py)
  stale_s: 0.3                  # no new frame for this long: the robot brakes
  seed: 11

follow:                         # closed-loop replanning (Planner.replan, hatraj follow)
  rate_hz: 10.0                 # replans per second; a new motion takes over one period later
  deadline_ms: 80.0             # each replan's planner deadline
  rest_deadline_ms: 640.0       # at rest with no plan (braked, waiting): the deadline doubles
                                #   with each cycle that found none, up to this (a robot at rest
                                #   can wait; a fixed 80 ms may never suffice on a slow CPU)
  first_candidates: 8           # sampled when the warm start does not pass
  order: [fallback]             # then, while none passes (planner.order's steps)
  fallback_reserve_ms: 40.0     # of the replan deadline kept for the fallback
  prediction_horizon_s: 0.2     # the human's capsules swept at constant velocity over this
  prediction_samples: 3         #   (copies at 0, 0.1, 0.2 s: the period being executed and the next)
  warm_timestep: 60             # SDEdit: the shifted previous plan noised to this timestep
  warm_candidates: 4            #   and denoised by one consistency step (0: shifted plan only)
  blend_s: [0.1, 0.2, 0.4, 0.8] # s: cross-fade into the new motion (C2), shortest within limits
  brake_s: [0.2, 0.4, 0.8]      # s: stop along the executing path when nothing valid is found
  keep_tolerance_m: 0.01        # the previous plan is kept while it ends this close to the goal
  keep_tolerance_deg: 2.0
  arrival_tolerance_m: 0.03     # at rest at the goal or with the tool this close to the plan's
  arrival_tolerance_deg: 6.0    #   end, the plan stays kept while the goal moves within this
                                #   (hysteresis: a jittering tracked hand, a hand that sways, do
                                #   not keep the robot replanning; < 5 cm / 10 deg)
  escape_steps: [0.05, 0.1, 0.2, 0.4, 0.8]  # rad: at rest inside what it plans around (a grown
                                #   or predicted person, or one who moved into it), straight
                                #   ways out on which no close pair closes in, shortest first
  escape_segments: 4            #   chained: a joint line bends, so the move that opens up and
                                #   leaves the closest pair farthest is taken, then the next
  goal_choice: nearest          # a replan's IK goal where no previous plan sets its branch:
                                #   nearest: the valid solution nearest the robot (max joint
                                #   difference; the shortest motion) | manipulability: the most
                                #   manipulable (the paper's choice, as Planner.plan makes)
  anticipation: minimum_jerk    # none | minimum_jerk: while the hand reaches, aim at the end of
                                #   the minimum-jerk reach fitted to the goal's history (Flash &
                                #   Hogan 1985; hatraj.planner.anticipation), not the goal now
  anticipation_window_s: 1.0    # s of the goal's history fitted
  anticipation_rate_hz: 30.0    # read at this rate (a body tracker's frame rate)
  anticipation_min_phase: 0.3   # trusted from this phase (t - t0) / D of the fitted reach on
  anticipation_residual_m: 0.01 # and while the fit's RMS residual is at most this (m)
  anticipation_min_speed: 0.05  # m/s: a goal slower than this over the window: the goal now
  anticipation_duration_s: [0.2, 3.0]  # s: reach durations fitted
  settle_s: 20.0                # s simulated after the human's last keyframe (the time budget;
                                #   motions toward a hand under the SSM bound last 5-16 s)
  n_scenes: 50                  # moving test scenes of the follow stage
  seed: 9090                    # their draw (hatraj scenes --moving --seed 9090)
