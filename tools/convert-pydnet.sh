#!/usr/bin/env bash
# Converts the PyDNet++ monocular depth network (research-only weights, kept outside the
# project in ../shared/models/pydnet/ or $SM_PYDNET_TFLITE) to .cache/models/pydnet.onnx with
# its manifest entry, for graphs/paper-rgb.toml. Skips, saying so, when the weights are absent.
set -euo pipefail
cd "$(dirname "$0")/.."
tflite="${SM_PYDNET_TFLITE:-../shared/models/pydnet/optimized_pydnet++.tflite}"
if [ ! -f "$tflite" ]; then
  echo "PyDNet++ weights not found at $tflite (set SM_PYDNET_TFLITE): graphs/paper-rgb.toml will not run"
  exit 0
fi
if [ -f .cache/models/pydnet.onnx ] && [ -f .cache/models/manifest.toml ]; then
  echo "PyDNet++: .cache/models/pydnet.onnx is there"
  exit 0
fi
venv=.cache/pyenv-models
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
"$venv/bin/pip" install --quiet numpy onnx==1.24.0 tflite==2.18.0
"$venv/bin/python" tools/models/pydnet_to_onnx.py --tflite "$tflite" --out .cache/models/pydnet.onnx
