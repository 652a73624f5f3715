#!/usr/bin/env bash
# Installs the `ffmpeg` and `ffprobe` commands that `source.video` decodes videos with (and
# that its test encodes a rendered walk with). Debian/Ubuntu only; does nothing when both
# are already there.
#
# Usage: tools/install-ffmpeg.sh
set -euo pipefail

if command -v ffmpeg >/dev/null 2>&1 && command -v ffprobe >/dev/null 2>&1; then
    echo "already installed: ffmpeg ffprobe"
    exit 0
fi
"$(dirname "$0")/apt-install.sh" ffmpeg
