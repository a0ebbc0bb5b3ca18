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
from hatraj.core.config import load_params, paper_formulation
yaml.safe_dump(paper_formulation(load_params("params.yaml")), open(sys.argv[1], "w"), sort_keys=False)
PY
python pipeline/train.py --variant jerk --params "$out/params.yaml" \
  --models "$out/models" --reports "$out/reports" --work "$out/work/train"
python pipeline/distill.py --variant jerk --params "$out/params.yaml" \
  --models "$out/models" --reports "$out/reports" --work "$out/work/distill"
