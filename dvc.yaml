stages:
  generate:
    cmd: python pipeline/generate.py --out data/generated --report reports/generate.json
    deps:
    - pipeline/generate.py
    - src/hatraj/__init__.py
    - src/hatraj/core
    - src/hatraj/data
    - src/hatraj/robot
    - src/hatraj/tracking/__init__.py
    - src/hatraj/tracking/runs.py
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
    - viewer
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
    - src/hatraj/__init__.py
    - src/hatraj/core
    - src/hatraj/data
    - src/hatraj/tracking/__init__.py
    - src/hatraj/tracking/runs.py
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
      - src/hatraj/__init__.py
      - src/hatraj/core
      - src/hatraj/data
      - src/hatraj/learning
      - src/hatraj/robot
      - src/hatraj/tracking/__init__.py
      - src/hatraj/tracking/runs.py
      - data/splits
      params:
      - model
      - diffusion
      - jerk
      - trainer
      - train
      - robot
      - collision
      outs:
      - models/diffusion-${item}.ckpt
      metrics:
      - reports/train-${item}.json:
          cache: false
      plots:
      - reports/curves/train-${item}.csv:
          cache: false
          x: epoch
          y: val_loss
  distill:
    foreach:
    - jerk
    - nojerk
    do:
      cmd: python pipeline/distill.py --variant ${item}
      deps:
      - pipeline/distill.py
      - src/hatraj/__init__.py
      - src/hatraj/core
      - src/hatraj/data
      - src/hatraj/learning
      - src/hatraj/robot
      - src/hatraj/tracking/__init__.py
      - src/hatraj/tracking/runs.py
      - models/diffusion-${item}.ckpt
      - data/splits
      params:
      - distill
      - jerk
      - trainer
      outs:
      - models/consistency-${item}.ckpt
      metrics:
      - reports/distill-${item}.json:
          cache: false
      plots:
      - reports/curves/distill-${item}.csv:
          cache: false
          x: epoch
          y: val_loss
  evaluate:
    cmd: python pipeline/evaluate.py
    deps:
    - pipeline/evaluate.py
    - src/hatraj/__init__.py
    - src/hatraj/core
    - src/hatraj/data
    - src/hatraj/evaluation
    - src/hatraj/execution
    - src/hatraj/learning
    - src/hatraj/planner
    - src/hatraj/robot
    - src/hatraj/sampling
    - src/hatraj/tracking/__init__.py
    - src/hatraj/tracking/pyfunc.py
    - src/hatraj/tracking/runs.py
    - data/splits/test.parquet
    - models/diffusion-jerk.ckpt
    - models/diffusion-nojerk.ckpt
    - models/consistency-jerk.ckpt
    - models/consistency-nojerk.ckpt
    - reports/dynamic.json      # the follow stage's metrics, merged into metrics.json
    params:
    - evaluate
    - refine
    - smoothing
    - guidance
    - consistency_guidance
    - jerk.dt
    - ik
    - execution
    - planner                 # the new-scene families: the product call as configured
    - correction
    - families
    - scene
    - generate.horizon
    - generate.plan_reversed
    - generate.rrtstar_iterations
    - generate.rrtstar_range
    - generate.goal_bias
    - generate.resample
    - viewer
    outs:
    - reports/per_scene.parquet
    - reports/viewer          # interactive 3-D viewers (offline HTML), viewer.scenes scenes
    - reports/success_vs_candidates.csv:
        cache: false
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
  follow:
    cmd: python pipeline/follow.py
    deps:
    - pipeline/follow.py
    - src/hatraj/__init__.py
    - src/hatraj/core
    - src/hatraj/data
    - src/hatraj/evaluation
    - src/hatraj/execution
    - src/hatraj/learning
    - src/hatraj/planner
    - src/hatraj/robot
    - src/hatraj/sampling
    - src/hatraj/tracking/__init__.py
    - src/hatraj/tracking/runs.py
    - models/consistency-jerk.ckpt
    params:
    - moving
    - follow
    - monitor                 # the monitored cell's run (dynamic_monitored)
    - scene
    - ik
    - planner
    - execution
    - evaluate
    - refine
    - smoothing
    - guidance
    - consistency_guidance
    - jerk.dt
    - generate.horizon
    - generate.plan_reversed
    - generate.goal_bias
    - generate.resample
    outs:
    - reports/follow          # one JSON line per moving scene and method (executed motions)
    - reports/dynamic.md:
        cache: false
    metrics:
    - reports/dynamic.json:
        cache: false

# the success-vs-candidates curve of the learned methods (`dvc plots show` / `dvc plots diff`)
plots:
- reports/success_vs_candidates.csv:
    x: candidates
    y: [consistency_jerk, consistency_nojerk, diffusion_jerk, diffusion_nojerk]
    title: Strict success vs sampled candidates
    x_label: candidates per scene
    y_label: strict success (%)
