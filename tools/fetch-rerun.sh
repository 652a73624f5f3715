#!/usr/bin/env bash
# Fetch the Rerun viewer/CLI whose version matches the SDK pinned in the workspace
# (rerun = "=0.36.3"). The PyPI wheel `rerun-sdk` ships the native binary at
# `rerun_sdk/rerun_cli/rerun`; a wheel is a zip file, so no Python environment is needed
# beyond pip's downloader. Result: .cache/rerun/rerun (gitignored).
#
# Usage: tools/fetch-rerun.sh            (from anywhere inside the repository)
#        RERUN_VERSION=0.36.3 tools/fetch-rerun.sh
#        RERUN_WHEEL=/path/rerun_sdk-0.36.3-...whl tools/fetch-rerun.sh   (offline)
set -euo pipefail

VERSION="${RERUN_VERSION:-0.36.3}"
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
CACHE="$ROOT/.cache"
DEST="$CACHE/rerun"
BIN="$DEST/rerun"

if [[ -x "$BIN" ]] && "$BIN" --version 2>/dev/null | grep -q "$VERSION"; then
    echo "rerun $VERSION already at $BIN"
    exit 0
fi

mkdir -p "$CACHE/wheels" "$DEST"

case "$(uname -m)" in
    x86_64) PLATFORM="manylinux_2_28_x86_64" ;;
    aarch64 | arm64) PLATFORM="manylinux_2_28_aarch64" ;;
    *) echo "fetch-rerun: unsupported machine $(uname -m)" >&2; exit 1 ;;
esac

WHEEL="${RERUN_WHEEL:-}"
if [[ -z "$WHEEL" ]]; then
    WHEEL="$(ls "$CACHE/wheels"/rerun_sdk-"$VERSION"-*.whl 2>/dev/null | head -n1 || true)"
fi
if [[ -z "$WHEEL" ]]; then
    if ! python3 -m pip --version >/dev/null 2>&1; then
        echo "fetch-rerun: python3 -m pip is not available; download rerun_sdk-$VERSION-*-$PLATFORM.whl" \
             "from https://pypi.org/project/rerun-sdk/$VERSION/#files and pass RERUN_WHEEL=PATH" >&2
        exit 1
    fi
    # --only-binary/--platform make pip pick the manylinux wheel regardless of the local
    # Python version (the wheel is abi3, so any CPython 3 tag matches).
    python3 -m pip download --no-deps --only-binary=:all: --platform "$PLATFORM" \
        --dest "$CACHE/wheels" "rerun-sdk==$VERSION"
    WHEEL="$(ls "$CACHE/wheels"/rerun_sdk-"$VERSION"-*.whl | head -n1)"
fi

# Extract only the viewer binary; unzip or python's zipfile, whichever exists.
if command -v unzip >/dev/null 2>&1; then
    unzip -o -j -q "$WHEEL" "rerun_sdk/rerun_cli/rerun" -d "$DEST"
else
    python3 - "$WHEEL" "$BIN" <<'PY'
import sys, zipfile
with zipfile.ZipFile(sys.argv[1]) as z, open(sys.argv[2], "wb") as out:
    out.write(z.read("rerun_sdk/rerun_cli/rerun"))
PY
fi
chmod +x "$BIN"
"$BIN" --version
echo "rerun viewer installed at $BIN"
