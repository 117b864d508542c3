#!/usr/bin/env bash
# The GPU path, measured in one short run (issue "A validation that can see a gain", item 4):
# the tiny pipeline with device cuda, then one S and one S+G EnvDrop validation run on it with
# device cuda, each stage's wall time printed. At most about 8 minutes on one GPU; run it with the
# device tool when a GPU is lent:  bash bench/gpu_check.sh  (OUT=... to keep the dataset elsewhere).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${OUT:-/tmp/envdream-gpu-check}"
PY="${PY:-.venv/bin/python}"
[ -x "$PY" ] || { make setup >/dev/null; }
"$PY" -c "import torch; assert torch.cuda.is_available(), 'no CUDA device'; print('device:', torch.cuda.get_device_name(0))"
rm -rf "$OUT"
start=$(date +%s)
"$PY" -m pipeline.cli run --profile tiny --out "$OUT" --set device=cuda --no-progress
mid=$(date +%s)
"$PY" -m pipeline.cli run --profile tiny --out "$OUT" --set device=cuda --no-progress --stages views,validate \
  --set 'validation.agents=[envdrop]' --set 'validation.conditions=[S,S+G]' --set validation.seeds=1
end=$(date +%s)
echo "tiny pipeline on cuda: $((mid - start)) s; EnvDrop S and S+G on cuda: $((end - mid)) s"
"$PY" - "$OUT" <<'PY'
import json, sys
from pathlib import Path
for f in sorted((Path(sys.argv[1]) / "validate" / "runs").glob("*.json")):
    r = json.loads(f.read_text())
    print(f.stem, "updates to best", r.get("updates_to_best"), "of", r.get("updates_run"), "seconds", r.get("seconds"))
PY
