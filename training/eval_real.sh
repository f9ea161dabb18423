#!/usr/bin/env bash
# Inlier ratios (coarse / top-128 / fine, training/README.md) of weights files on the real indoor pairs of
# ../shared/data, upright and uncropped, one evaluate.py call per set (every file on the same samples).
#   training/eval_real.sh W.safetensors...     (IGASA_VENV, IGASA_REAL_SETS override the defaults)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
py="${IGASA_VENV:-/root/.cache/igasa/venv}/bin/python"
data="$here/../../shared/data"
sets="${IGASA_REAL_SETS:-geotransformer_demo predator_demo open3d_feature_pair pcl_pairwise_captures}"
for s in $sets; do
  [ -d "$data/$s" ] || { echo "== $s: not present, skipped"; continue; }
  echo "== $s"
  OMP_NUM_THREADS=1 "$py" "$here/evaluate.py" --weights "$@" --val-data "$data/$s" --rotations none \
    --crop-points 0 --threads 1
done
