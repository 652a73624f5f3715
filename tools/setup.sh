#!/usr/bin/env bash
# Set-up: fetches the native pieces that crates.io does not ship (the ONNX Runtime shared
# library and the Rerun viewer, both from PyPI wheels, into .cache/), then builds every
# binary. `--fetch-only` skips the build (CI builds in debug itself).
set -euo pipefail
cd "$(dirname "$0")/.."
tools/fetch-onnxruntime.sh
tools/fetch-rerun.sh
if [ "${1:-}" != "--fetch-only" ]; then
  cargo build --release --workspace --bins
fi
