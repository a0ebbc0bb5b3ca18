#!/usr/bin/env bash
# Train + distil the paper-faithful `jerk` variant (pose condition only, absolute trajectory
# parameterization, no goal inpainting) on the default profile's splits, for the ablation
# row "paper-faithful model + paper inference" (reports/ablation.md). Writes under
# build/paper-faithful/ (params file, checkpoints, stage reports); MLflow runs as usual.
set -euo pipefail
out=${1:-build/paper-faithful}
mkdir -p "$out/models" "$out/reports"
python - "$out/params.yaml" <<'PY'
import sys, yaml
p = yaml.safe_load(open("params.yaml"))
p["model"]["condition_q_goal"] = False
p["diffusion"]["parameterization"] = "absolute"
p["diffusion"]["inpaint_goal"] = False
p["refine"]["enabled"] = False
p["smoothing"]["modes"] = 0
p["jerk"]["modes"] = 0  # the paper's lossJerk: the raw estimate, lambda 1e-9
p["jerk"]["lambda_jerk"] = 1.0e-9
p["distill"]["sample_timesteps"] = [199, 132, 66, 0]  # Algorithm 2, M = 4
p["consistency_guidance"].update(scale=0.5, last_steps=-1)  # guided at every step
yaml.safe_dump(p, open(sys.argv[1], "w"), sort_keys=False)
PY
python pipeline/train.py --variant jerk --params "$out/params.yaml" \
  --models "$out/models" --reports "$out/reports" --work "$out/work/train"
python pipeline/distill.py --variant jerk --params "$out/params.yaml" \
  --models "$out/models" --reports "$out/reports" --work "$out/work/distill"
