#!/usr/bin/env bash
# Installs what the `llama-cpp-2` crate (stages/answer/llama) needs to build its vendored
# llama.cpp: cmake (drives the C++ build) and libclang-dev (bindgen generates the FFI).
# Debian/Ubuntu only (tools/apt-install.sh); does nothing when both are already there.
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
"$(dirname "$0")/apt-install.sh" "${missing[@]}"
