#!/usr/bin/env bash
# Keeps every weights file a run writes: copies RUN/weights.safetensors to OUT/<run>_<step>.safetensors whenever
# its igasa.iterations metadata changes (each --ckpt-minutes checkpoint overwrites the run's file).
#   training/snapshot_weights.sh RUN_DIR OUT_DIR [STEP_OFFSET (steps before --init-weights, added to the name)]
set -euo pipefail
run="$1"; out="$2"; offset="${3:-0}"; name="$(basename "$(cd "$run" && pwd)")"
mkdir -p "$out"
while true; do
  f="$run/weights.safetensors"
  if [ -f "$f" ]; then
    it=$(python3 - "$f" <<'PY'
import json, struct, sys
try:
    with open(sys.argv[1], "rb") as fh:
        n = struct.unpack("<Q", fh.read(8))[0]
        print(int(json.loads(fh.read(n)).get("__metadata__", {}).get("igasa.iterations", "")))
except Exception:  # file being rewritten: try at the next poll
    print("")
PY
)
    if [ -n "$it" ]; then
      dst="$out/${name}_$((it + offset)).safetensors"
      if [ ! -f "$dst" ]; then cp "$f" "$dst.tmp" && mv "$dst.tmp" "$dst" && echo "$(date +%T) $dst"; fi
    fi
  fi
  sleep "${SNAPSHOT_POLL_S:-120}"
done
