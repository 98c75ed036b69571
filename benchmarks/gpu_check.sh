#!/usr/bin/env bash
# The one prepared GPU check, for whenever a CUDA machine is available (a few minutes): a short
# bf16 fit of the SUMO quick profile on the GPU, its test, and the inference benchmark on CUDA.
# Writes benchmarks/gpu_check.md (commit it). Usage: benchmarks/gpu_check.sh [OUT_DIR]
# PYTHON: the interpreter (default .venv/bin/python), e.g. a GPU machine's own, whose torch
# is CUDA's; it needs this package's requirements (pyproject.toml) importable, and the SUMO
# recordings in its cache (SAFECAST_CACHE) or SUMO to simulate them.
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-outputs/gpu_check}"
report=benchmarks/gpu_check.md
python="${PYTHON:-.venv/bin/python}"
command -v nvidia-smi >/dev/null || { echo "no nvidia-smi: this check needs a CUDA GPU"; exit 2; }
"$python" -c "import torch, sys; sys.exit(0 if torch.cuda.is_available() else 3)" \
  || { echo "$python's torch sees no CUDA device (install a CUDA wheel of torch, or set PYTHON)"; exit 3; }
export WANDB_MODE=offline
run=(--config experiments/sumo.yaml --config experiments/quick.yaml
     --trainer.accelerator gpu --trainer.devices 1 --trainer.precision bf16-mixed
     --trainer.max_steps 300 --data.init_args.num_workers 4
     --trainer.default_root_dir "$out" --overwrite true)
{
  echo "# benchmarks/gpu_check.sh, $(date -u +%Y-%m-%dT%H:%MZ), commit $(git rev-parse --short HEAD)"
  echo; echo '```'
  nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv
  start=$(date +%s)
  "$python" -m safecast.cli fit "${run[@]}" 2>&1 | grep -E "Epoch|error|RSS" | tail -3
  echo "fit, 300 steps bf16: $(( $(date +%s) - start )) s"
  "$python" -m safecast.cli test "${run[@]}" --ckpt_path last --trainer.logger false 2>&1 \
    | grep -E "test/rmse_avg|cv/rmse_avg|test/ade " || true
  "$python" -m benchmarks.bench_infer --device cuda
  echo '```'
} | tee "$report"
