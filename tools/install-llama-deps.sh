#!/usr/bin/env bash
# Installs what the `llama-cpp-2` crate (stages/vlm-llama) needs to build its vendored
# llama.cpp: cmake (drives the C++ build) and libclang-dev (bindgen generates the FFI).
# Debian/Ubuntu only; does nothing when both are already there. Runs apt-get as root, or
# through sudo when that is available.
#
# Usage: tools/install-llama-deps.sh
set -euo pipefail

missing=()
command -v cmake >/dev/null 2>&1 || missing+=(cmake)
# libclang-dev ships an unversioned libclang.so (what bindgen's clang-sys looks for).
if ! dpkg-query -W -f='${Status}' libclang-dev 2>/dev/null | grep -q "install ok installed"; then
    missing+=(libclang-dev)
fi
if [[ ${#missing[@]} -eq 0 ]]; then
    echo "already installed: cmake libclang-dev"
    exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
    echo "missing ${missing[*]} and no apt-get here: install them with your package manager" >&2
    exit 1
fi
SUDO=()
if [[ "$(id -u)" -ne 0 ]]; then
    command -v sudo >/dev/null 2>&1 || { echo "need root (or sudo) to install ${missing[*]}" >&2; exit 1; }
    SUDO=(sudo)
fi
echo "installing: ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
"${SUDO[@]}" apt-get install -y --no-install-recommends "${missing[@]}" \
  || { "${SUDO[@]}" apt-get update && "${SUDO[@]}" apt-get install -y --no-install-recommends "${missing[@]}"; }
