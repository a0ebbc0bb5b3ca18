stages:
  generate:
    cmd: python pipeline/generate.py --out data/generated --report reports/generate.json
    deps:
    - pipeline/generate.py
    - src/hatraj/_array.py
    - src/hatraj/_imports.py
    - src/hatraj/collision.py
    - src/hatraj/components.py
    - src/hatraj/config.py
    - src/hatraj/dataset.py
    - src/hatraj/generate.py
    - src/hatraj/geometry.py
    - src/hatraj/ik.py
    - src/hatraj/io.py
    - src/hatraj/kinematics.py
    - src/hatraj/mesh_check.py
    - src/hatraj/planning.py
    - src/hatraj/progress.py
    - src/hatraj/robot.py
    - src/hatraj/scene.py
    - src/hatraj/tracking.py
    - src/hatraj/trajectory.py
    params:
    - robot
    - collision
    - scene
    - ik
    - generate.n_scenes
    - generate.shard_size
    - generate.seed
    - generate.rrt_fraction
    - generate.horizon
    - generate.plan_reversed
    - generate.rrt_range
    - generate.rrtstar_range
    - generate.goal_bias
    - generate.rrt_max_iterations
    - generate.rrtstar_iterations
    - generate.shortcut
    - generate.smooth_bspline
    - generate.resample
    outs:
    - data/generated:
        persist: true
    metrics:
    - reports/generate.json:
        cache: false
  split:
    cmd: python pipeline/split.py --data data/generated --out data/splits --report reports/split.json
    deps:
    - pipeline/split.py
    - src/hatraj/config.py
    - src/hatraj/dataset.py
    - src/hatraj/io.py
    - src/hatraj/split.py
    - src/hatraj/tracking.py
    - data/generated
    params:
    - split
    outs:
    - data/splits
    metrics:
    - reports/split.json:
        cache: false
  train:
    foreach:
    - jerk
    - nojerk
    do:
      cmd: python pipeline/train.py --variant ${item}
      deps:
      - pipeline/train.py
      - src/hatraj/_array.py
      - src/hatraj/collision.py
      - src/hatraj/components.py
      - src/hatraj/config.py
      - src/hatraj/data.py
      - src/hatraj/dataset.py
      - src/hatraj/ddpm.py
      - src/hatraj/diffusion.py
      - src/hatraj/geometry.py
      - src/hatraj/io.py
      - src/hatraj/kinematics.py
      - src/hatraj/losses.py
      - src/hatraj/mesh_check.py
      - src/hatraj/models/__init__.py
      - src/hatraj/models/unet.py
      - src/hatraj/progress.py
      - src/hatraj/robot.py
      - src/hatraj/sampling.py
      - src/hatraj/tracking.py
      - src/hatraj/train.py
      - data/splits
      params:
      - model
      - diffusion
      - jerk
      - train
      - robot
      - collision
      outs:
      - models/diffusion-${item}.ckpt
      metrics:
      - reports/train-${item}.json:
          cache: false
  distill:
    foreach:
    - jerk
    - nojerk
    do:
      cmd: python pipeline/distill.py --variant ${item}
      deps:
      - pipeline/distill.py
      - src/hatraj/_array.py
      - src/hatraj/collision.py
      - src/hatraj/components.py
      - src/hatraj/config.py
      - src/hatraj/consistency.py
      - src/hatraj/data.py
      - src/hatraj/dataset.py
      - src/hatraj/ddpm.py
      - src/hatraj/diffusion.py
      - src/hatraj/distill.py
      - src/hatraj/geometry.py
      - src/hatraj/io.py
      - src/hatraj/kinematics.py
      - src/hatraj/losses.py
      - src/hatraj/mesh_check.py
      - src/hatraj/models/__init__.py
      - src/hatraj/models/unet.py
      - src/hatraj/progress.py
      - src/hatraj/robot.py
      - src/hatraj/sampling.py
      - src/hatraj/tracking.py
      - src/hatraj/train.py
      - models/diffusion-${item}.ckpt
      - data/splits
      params:
      - distill
      - jerk
      outs:
      - models/consistency-${item}.ckpt
      metrics:
      - reports/distill-${item}.json:
          cache: false
  evaluate:
    cmd: python pipeline/evaluate.py
    deps:
    - pipeline/evaluate.py
    - src/hatraj/_array.py
    - src/hatraj/baselines.py
    - src/hatraj/collision.py
    - src/hatraj/components.py
    - src/hatraj/config.py
    - src/hatraj/consistency.py
    - src/hatraj/data.py
    - src/hatraj/dataset.py
    - src/hatraj/ddpm.py
    - src/hatraj/diffusion.py
    - src/hatraj/evaluate.py
    - src/hatraj/figures.py
    - src/hatraj/geometry.py
    - src/hatraj/ik.py
    - src/hatraj/io.py
    - src/hatraj/kinematics.py
    - src/hatraj/losses.py
    - src/hatraj/mesh_check.py
    - src/hatraj/metrics.py
    - src/hatraj/mlflow_model.py
    - src/hatraj/models/__init__.py
    - src/hatraj/models/unet.py
    - src/hatraj/planner.py
    - src/hatraj/planning.py
    - src/hatraj/progress.py
    - src/hatraj/refinement.py
    - src/hatraj/report.py
    - src/hatraj/robot.py
    - src/hatraj/sampling.py
    - src/hatraj/scene.py
    - src/hatraj/selection.py
    - src/hatraj/tracking.py
    - src/hatraj/trajectory.py
    - data/splits/test.parquet
    - models/diffusion-jerk.ckpt
    - models/diffusion-nojerk.ckpt
    - models/consistency-jerk.ckpt
    - models/consistency-nojerk.ckpt
    params:
    - evaluate
    - refine
    - smoothing
    - guidance
    - consistency_guidance
    - jerk.dt
    - ik
    - generate.horizon
    - generate.plan_reversed
    - generate.rrtstar_iterations
    - generate.rrtstar_range
    - generate.goal_bias
    - generate.resample
    outs:
    - reports/per_scene.parquet
    - reports/tables.md:
        cache: false
    metrics:
    - reports/metrics.json:
        cache: false
    plots:
    - reports/figures/scene.png:
        cache: false
    - reports/figures/noise_injection.png:
        cache: false
    - reports/figures/diffusion_chain.png:
        cache: false
    - reports/figures/consistency_steps.png:
        cache: false
    - reports/figures/comparison.png:
        cache: false
