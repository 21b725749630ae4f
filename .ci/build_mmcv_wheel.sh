#!/usr/bin/env bash
# Build (once) a CPU-ops mmcv 2.1.0 wheel for torch 2.13.0 / CPython 3.11 and cache it.
# Usage: .ci/build_mmcv_wheel.sh            -> prints the wheel path on the last line of stdout
# Env:   CAMROT_WHEEL_CACHE (default ~/.cache/camrot/wheels), PYTHON (default python3.11), MAX_JOBS (default 2)
# Cost:  ~16 min on 2 cores from scratch; a cached wheel is reused instantly.
set -euo pipefail
MMCV_VERSION=2.1.0
TORCH_VERSION=2.13.0
CACHE="${CAMROT_WHEEL_CACHE:-$HOME/.cache/camrot/wheels}"
PY="${PYTHON:-python3.11}"
mkdir -p "$CACHE"
# The tag records the torch it was compiled against: the C++ ops ABI is torch-version specific.
TAG="torch${TORCH_VERSION}"
found=$(ls "$CACHE"/$TAG/mmcv-${MMCV_VERSION}-*.whl 2>/dev/null | head -n1 || true)
if [[ -n "$found" ]]; then
  echo "mmcv wheel cached: $found" >&2
  echo "$found"
  exit 0
fi
exec 9>"$CACHE/.build.lock"          # serialise concurrent builders
flock 9
found=$(ls "$CACHE"/$TAG/mmcv-${MMCV_VERSION}-*.whl 2>/dev/null | head -n1 || true)
if [[ -n "$found" ]]; then echo "$found"; exit 0; fi

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
echo "building mmcv ${MMCV_VERSION} with CPU ops in $work (this takes ~16 min on 2 cores)" >&2
start=$(date +%s)
"$PY" -m venv "$work/venv"
export PATH="$work/venv/bin:$PATH"   # torch uses ninja (parallel, MAX_JOBS) only if it is on PATH
"$work/venv/bin/pip" install -q "torch==${TORCH_VERSION}" wheel ninja "numpy<2" packaging \
  addict mmengine==0.10.7 pyyaml yapf opencv-python-headless==4.11.0.86 >&2
# torch's metadata asks setuptools>=77, but mmcv 2.1.0's setup.py needs setuptools<70 (pkg_resources APIs);
# the build never imports torch's setuptools-dependent parts, so downgrade in a separate call.
"$work/venv/bin/pip" install -q "setuptools<70" >&2
mkdir -p "$work/out"
MMCV_WITH_OPS=1 FORCE_CUDA=0 MAX_JOBS="${MAX_JOBS:-2}" \
  "$work/venv/bin/pip" wheel --no-build-isolation --no-deps --no-binary mmcv \
  -w "$work/out" "mmcv==${MMCV_VERSION}" >&2
mkdir -p "$CACHE/$TAG"
whl=$(ls "$work"/out/mmcv-*.whl | head -n1)
cp "$whl" "$CACHE/$TAG/.tmp.$(basename "$whl")"
mv "$CACHE/$TAG/.tmp.$(basename "$whl")" "$CACHE/$TAG/$(basename "$whl")"
echo "built in $(( $(date +%s) - start )) s" >&2
echo "$CACHE/$TAG/$(basename "$whl")"
