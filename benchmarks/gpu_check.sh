#!/usr/bin/env bash
# The one prepared GPU check, for whenever a CUDA machine is available (a few minutes): a short
# bf16 fit on the shared ApolloScape files on the GPU, its test, and the inference benchmark on
# CUDA on the same files' batches. Writes benchmarks/gpu_check.md (commit it).
# Usage: benchmarks/gpu_check.sh [OUT_DIR]
# PYTHON: the interpreter (default .venv/bin/python), e.g. a GPU machine's own, whose torch is
#   CUDA's; it needs this package's requirements importable but for SUMO, wandb and submitit,
#   which the check does not use (`make gpu-carry` gathers the rest as wheels).
# APOLLOSCAPE: the folder of ApolloScape trajectory files (default: the shared ones).
# ACCELERATOR=cpu: a rehearsal of the same steps on the CPU (fewer steps and timed batches),
#   which writes its report under OUT_DIR instead: it checks the interpreter's packages, not
#   the GPU.
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-outputs/gpu_check}"
python="${PYTHON:-.venv/bin/python}"
apollo="${APOLLOSCAPE:-../shared/data/apolloscape/prediction_train}"
accelerator="${ACCELERATOR:-gpu}"
[ -d "$apollo" ] || { echo "no ApolloScape files at $apollo (set APOLLOSCAPE)"; exit 2; }
if [ "$accelerator" = gpu ]; then
  report=benchmarks/gpu_check.md steps=300 device=cuda timing=()
  command -v nvidia-smi >/dev/null || { echo "no nvidia-smi: this check needs a CUDA GPU"; exit 2; }
  "$python" -c "import torch, sys; sys.exit(0 if torch.cuda.is_available() else 3)" \
    || { echo "$python's torch sees no CUDA device (install a CUDA wheel of torch, or set PYTHON)"; exit 3; }
else
  mkdir -p "$out"
  report="$out/gpu_check.md" steps=20 device=cpu timing=(--batches 3 --warmup 1 --rounds 1)
fi
export WANDB_MODE=offline
logger="[{class_path: lightning.pytorch.loggers.CSVLogger, init_args: {save_dir: $out, name: csv}}]"
run=(--config experiments/apolloscape.yaml --data.init_args.paths "[$apollo]"
     --trainer.accelerator "$accelerator" --trainer.devices 1 --trainer.precision bf16-mixed
     --trainer.max_steps "$steps" --trainer.logger "$logger" --data.init_args.num_workers 4
     --trainer.default_root_dir "$out" --overwrite true)
{
  echo "# benchmarks/gpu_check.sh, $(date -u +%Y-%m-%dT%H:%MZ), commit $(git rev-parse --short HEAD 2>/dev/null || echo unknown), $accelerator"
  echo; echo '```'
  "$python" -c "import torch, lightning; print('torch', torch.__version__, 'lightning', lightning.__version__)"
  if [ "$accelerator" = gpu ]; then nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv; fi
  start=$(date +%s)
  "$python" -m safecast.cli fit "${run[@]}" 2>&1 | grep -E "Epoch|Error|error|RSS" | tail -3
  echo "fit, $steps steps bf16-mixed: $(( $(date +%s) - start )) s"
  "$python" -m safecast.cli test "${run[@]}" --ckpt_path last --trainer.logger false 2>&1 \
    | grep -E "test/wsade|cv/wsade|test/rmse_avg|Error|error" || true
  "$python" -m benchmarks.bench_infer --device "$device" --source apolloscape --apollo "$apollo" \
    "${timing[@]}"
  echo '```'
} | tee "$report"
