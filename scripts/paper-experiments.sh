#!/usr/bin/env bash
# The paper's experiments with the built-in model, as in the issue notes: one folder per
# experiment under OUT (default runs/eval), each with CSV, JSON, PNG/SVG plots and report.md.
# Needs a release build (cargo build --release) and, for ModelNet and the scans, ../shared/data.
# The noise experiment's average-pool model comes from
#   pnlk train lk --config crates/pnlk/models/avg-pool.toml --out runs/avg
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-runs/eval}
pnlk=target/release/pnlk
data=../shared/data
"$pnlk" eval angle --out "$out/angle-procedural"
if [ -d "$data/modelnet" ]; then
  "$pnlk" eval angle --data "modelnet40=$data/modelnet" --out "$out/angle-modelnet"
  # Section 4.3, partial views (both built-in models; about 9 minutes on 2 cores).
  "$pnlk" eval partial --trials 20 --shapes 2 --data procedural "modelnet40=$data/modelnet" \
    --out "$out/partial"
else
  "$pnlk" eval partial --trials 20 --shapes 2 --out "$out/partial"
fi
if [ -d "$data" ]; then
  "$pnlk" eval scans --out "$out/scans"
  "$pnlk" eval scan-to-model --out "$out/scan-to-model"
fi
"$pnlk" eval cost --out "$out/cost"
if [ -f runs/avg/best.safetensors ]; then
  "$pnlk" eval noise --model crates/pnlk/models/default.safetensors --model runs/avg/best.safetensors \
    --out "$out/noise"
else
  "$pnlk" eval noise --out "$out/noise"
fi
"$pnlk" eval time --out "$out/time"
