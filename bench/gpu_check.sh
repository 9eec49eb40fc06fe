#!/usr/bin/env bash
# Run on a machine with a GPU (e.g. a lent device machine, from the repository root):
#   bash bench/gpu_check.sh            # installs what is missing, then bench/gpu_check.py on cuda and cpu
# Prints updates/s per learner component on both devices and copies the JSON to $OUT when set.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-python3}
if ! "$PY" -c "import torch, mujoco, gymnasium, pydantic, safetensors, scipy" 2>/dev/null; then
  "$PY" -m pip install --quiet -e . || "$PY" -m pip install --quiet --no-deps -e .
fi
"$PY" -c "import torch; print('torch', torch.__version__, 'cuda', torch.cuda.is_available())"
"$PY" bench/gpu_check.py --device cuda --updates "${UPDATES:-3000}"
"$PY" bench/gpu_check.py --device cpu --updates "${CPU_UPDATES:-300}"
if [ -n "${OUT:-}" ]; then cp bench/results/speed/gpu_check_*.json "$OUT"/; fi
