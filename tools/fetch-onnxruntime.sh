#!/usr/bin/env bash
# Fetches the ONNX Runtime shared library that every SpatialMind model stage loads at run
# time (the `ort` crate is built with `load-dynamic`, so no library is linked at build time).
#
# Source: the PyPI wheel onnxruntime==1.32.0, file onnxruntime/capi/libonnxruntime.so.1.32.0.
# Result: <repo>/.cache/onnxruntime/libonnxruntime.so.1.32.0 (gitignored). sm-onnx finds it
# there by itself; set ORT_DYLIB_PATH to use a library elsewhere.
#
# Usage: tools/fetch-onnxruntime.sh            (needs python3 with pip and network access
#                                               to PyPI, or a pip cache that holds the wheel)
set -euo pipefail

VERSION="1.32.0"
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
CACHE="$REPO/.cache"
WHEELS="$CACHE/wheels"
DEST="$CACHE/onnxruntime"
LIB="libonnxruntime.so.$VERSION"
# sha256 of the library in the manylinux_2_28 x86_64 wheel (the same for every cpXY tag we
# checked); other platforms print their hash without a check.
SHA256_X86_64="6c1585d1bbf45b0712ea4a21b705c5fcb4ba04ff2e30f1fbf81a49faf658638f"

if [[ -f "$DEST/$LIB" ]]; then
    echo "already present: $DEST/$LIB"
    exit 0
fi

case "$(uname -m)" in
    x86_64) PLATFORM="manylinux_2_28_x86_64" ;;
    aarch64) PLATFORM="manylinux_2_28_aarch64" ;;
    *) echo "unsupported machine $(uname -m): install onnxruntime $VERSION yourself and set ORT_DYLIB_PATH" >&2; exit 1 ;;
esac
PYVER="$(python3 -c 'import sys; print(f"{sys.version_info[0]}{sys.version_info[1]}")')"

mkdir -p "$WHEELS" "$DEST"
# The wheel is built per CPython version; ask pip for this interpreter's, on this platform.
python3 -m pip download --no-deps --only-binary=:all: \
    --platform "$PLATFORM" --python-version "$PYVER" \
    --dest "$WHEELS" "onnxruntime==$VERSION" \
  || python3 -m pip download --no-deps --only-binary=:all: --dest "$WHEELS" "onnxruntime==$VERSION"

WHEEL="$(ls "$WHEELS"/onnxruntime-"$VERSION"-*.whl | head -n 1)"
echo "wheel: $WHEEL"
EXPECTED=""
[[ "$(uname -m)" == "x86_64" ]] && EXPECTED="$SHA256_X86_64"
python3 - "$WHEEL" "$DEST" "$LIB" "$EXPECTED" <<'PY'
import hashlib, os, sys, zipfile
wheel, dest, lib, expected = sys.argv[1:5]
member = f"onnxruntime/capi/{lib}"
with zipfile.ZipFile(wheel) as z:
    data = z.read(member)
digest = hashlib.sha256(data).hexdigest()
print(f"sha256 {digest}")
if expected and digest != expected:
    sys.exit(f"unexpected sha256 for {member}: {digest}, expected {expected}")
tmp = os.path.join(dest, lib + ".part")
with open(tmp, "wb") as f:
    f.write(data)
os.replace(tmp, os.path.join(dest, lib))
PY
echo "installed: $DEST/$LIB"
