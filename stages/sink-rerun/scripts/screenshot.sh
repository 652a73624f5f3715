#!/usr/bin/env bash
# Screenshot of a recording in the real Rerun viewer, without a display or GPU.
#
# Usage: stages/sink-rerun/scripts/screenshot.sh RUN.rrd OUT.png [WIDTHxHEIGHT]
#
# Needs: the viewer from tools/fetch-rerun.sh, and `apt-get install xvfb xauth
# mesa-vulkan-drivers` (Xvfb + Mesa's lavapipe software Vulkan). The GL backend
# (llvmpipe) does not work: the viewer needs R32Float render targets, which Mesa's GL
# driver lacks; lavapipe Vulkan has them. The Xvfb screen is made larger than the window
# so that the pointer (screen centre) does not hover over the view and add a tooltip.
# The viewer renders at scale 2; the result is halved to the window size.
set -euo pipefail
RRD="$1"
OUT="$2"
SIZE="${3:-1600x900}"
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/../../.." && pwd)"
BIN="${SM_RERUN_BIN:-$ROOT/.cache/rerun/rerun}"
[[ -x "$BIN" ]] || { echo "no viewer at $BIN: run tools/fetch-rerun.sh" >&2; exit 1; }
command -v xvfb-run >/dev/null || { echo "xvfb-run missing: apt-get install xvfb xauth mesa-vulkan-drivers" >&2; exit 1; }
TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT
# The viewer exits non-zero after writing the screenshot (a shutdown panic in 0.36.3
# under Xvfb), so success is judged by the file.
timeout 180 xvfb-run -a -s "-screen 0 3840x2160x24" env WGPU_BACKEND=vulkan \
    "$BIN" "$RRD" --renderer vulkan --screenshot-to "$TMP/full.png" --window-size "$SIZE" \
    >"$TMP/viewer.log" 2>&1 || true
if [[ ! -s "$TMP/full.png" ]]; then
    echo "viewer wrote no screenshot; its log:" >&2
    tail -20 "$TMP/viewer.log" >&2
    exit 1
fi
python3 "$HERE/png_half.py" "$TMP/full.png" "$OUT"
echo "wrote $OUT"
