#!/usr/bin/env bash
# Creates the training virtual environment if it is missing, and builds the C API the preprocessing needs.
#   training/setup_venv.sh            -> venv at $IGASA_VENV (default /root/.cache/igasa/venv)
# Needs: python3 with the venv module (Debian: apt-get install python3-venv), cmake, ninja, a C++17 compiler and
# the library's dependencies (Eigen, FLANN, yaml-cpp, nlohmann-json, zlib) for libigasa_capi.so.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/.." && pwd)"
venv="${IGASA_VENV:-/root/.cache/igasa/venv}"
# Ready means torch imports: a venv left half-made by a failed install is completed, not skipped.
if ! "$venv/bin/python" -c "import torch, numpy, safetensors, yaml" >/dev/null 2>&1; then
  if [ ! -x "$venv/bin/python" ]; then
    echo "creating $venv"
    python3 -m venv "$venv"
  else
    echo "completing $venv"
  fi
  "$venv/bin/pip" install --upgrade pip || echo "pip upgrade failed; going on with the venv's pip"
  # CPU wheel of torch first (no CUDA download); where that index cannot be reached (offline mirrors serve
  # PyPI only) the PyPI wheel is installed instead: it bundles CUDA libraries (~5.5 GB) but trains on the CPU.
  # IGASA_TORCH_INDEX= (empty) skips the CPU index.
  index="${IGASA_TORCH_INDEX-https://download.pytorch.org/whl/cpu}"
  if ! "$venv/bin/python" -c "import torch" >/dev/null 2>&1; then
    if [ -z "$index" ] || ! "$venv/bin/pip" install --retries 1 --timeout 30 --index-url "$index" "torch>=2.1"; then
      echo "torch from ${index:-<none>} not installed; installing the PyPI wheel"
      "$venv/bin/pip" install "torch>=2.1"
    fi
  fi
  "$venv/bin/pip" install -r "$here/requirements.txt"
else
  echo "venv present: $venv"
fi
if [ -z "${IGASA_CAPI_LIB:-}" ] && ! ls "$repo"/build*/libigasa_capi.so >/dev/null 2>&1; then
  echo "building libigasa_capi.so in $repo/build-train"
  launcher=()
  command -v ccache >/dev/null && launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
  cmake -S "$repo" -B "$repo/build-train" -G Ninja -DIGASA_BUILD_PCL=OFF -DIGASA_BUILD_TESTS=OFF "${launcher[@]}"
  nice ninja -C "$repo/build-train" igasa_capi
fi
"$venv/bin/python" -c "import sys; sys.path.insert(0, '$here'); from igasa import preprocess as p; print('C API', p.version(), 'at', p.find_library())"
