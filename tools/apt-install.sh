#!/usr/bin/env bash
# Installs Debian/Ubuntu packages with apt-get, as root or through sudo, refreshing the
# package lists once if the first try fails (a fresh machine may have none).
#
# Usage: tools/apt-install.sh PACKAGE...
set -euo pipefail

if ! command -v apt-get >/dev/null 2>&1; then
    echo "missing $* and no apt-get here: install them with your package manager" >&2
    exit 1
fi
SUDO=()
if [[ "$(id -u)" -ne 0 ]]; then
    command -v sudo >/dev/null 2>&1 || { echo "need root (or sudo) to install $*" >&2; exit 1; }
    SUDO=(sudo)
fi
echo "installing: $*"
export DEBIAN_FRONTEND=noninteractive
"${SUDO[@]}" apt-get install -y --no-install-recommends "$@" \
  || { "${SUDO[@]}" apt-get update && "${SUDO[@]}" apt-get install -y --no-install-recommends "$@"; }
