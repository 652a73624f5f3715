#!/usr/bin/env bash
# One command from a fresh clone to an answer and a recording: set-up (ONNX Runtime, the
# Rerun viewer, release build), a rendered demo scene from a bundled real VSI-Bench layout
# (once), then the demo graph.
#
#   tools/demo.sh ["question"]
set -euo pipefail
cd "$(dirname "$0")/.."
tools/setup.sh
SMRUN=target/release/smrun
if [ ! -f scenes/demo/camera.json ]; then
  "$SMRUN" scene render --vsibench data/vsibench/arkitscenes_meta_info_val.json \
    --scene 41069025 --frames 200 --seed 7 --out scenes/demo
fi
QUESTION="${1:-How many chair(s) are in this room?}"
OUT="runs/demo-$(date +%Y%m%d-%H%M%S)"
"$SMRUN" graphs/demo.toml --query "$QUESTION" --out "$OUT"
echo "outputs in $OUT (open the recording with: .cache/rerun/rerun $OUT/run.rrd)"
