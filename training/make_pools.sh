#!/usr/bin/env bash
# Writes the synthetic pair pools of training/LOG.md ("Data pools") with their logged igasa_synth commands, split
# into chunks of --chunk pairs run --jobs at a time (pair i depends only on (seed, i), so a chunked pool is the
# same as one call). Chunks whose pairs are all present are skipped: rerunning completes an interrupted pool.
#   training/make_pools.sh [--synth build/apps/igasa_synth] [--jobs 2] [--chunk 50] [--list] POOL...
#   POOL: a name below, or "indoor" (the scratch_all mix + its held-out pool), "lineage" (the three pools the
#   shipped indoor file's last stage also saw), "smooth" (the TSDF-like class and its held-out pool), "outdoor", "object".
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/.." && pwd)"
synth="$repo/build/apps/igasa_synth"
jobs=2
chunk=50
list=0
pools=()
while [ $# -gt 0 ]; do
  case "$1" in
    --synth) synth="$2"; shift 2 ;;
    --jobs) jobs="$2"; shift 2 ;;
    --chunk) chunk="$2"; shift 2 ;;
    --list) list=1; shift ;;
    -h|--help) sed -n '2,/^set -euo/p' "$0" | sed '$d'; exit 0 ;;
    *) pools+=("$1"); shift ;;
  esac
done

thick="--frames 12 --sweep-scale 2 --fragment-voxel 0.02"
dense="--sweep-scale 2 --frames 12 --density 2.5 --fragment-voxel 0.02"
# TSDF-like surfaces: the dense class with each fused point moved onto its 3 cm neighbourhood's plane and 2 mm of noise
# after fusion (fine-scale roughness of real 3DMatch fragments; LOG "Session 29").
smooth="$dense --smooth 0.03 --post-noise 0.002"
# name | kind | seed | first | pairs | extra flags   (one row per igasa_synth call of the log)
specs="synth_val_lowov|indoor|7171|0|24|--overlap-min 0.10 --overlap-max 0.30 --fragment-voxel 0.02
synth_train2|indoor|5151|1000|600|--fragment-voxel 0.02
synth_train3|indoor|8282|2000|500|--overlap-min 0.10 --overlap-max 0.35 --fragment-voxel 0.02
synth_train4|indoor|8383|3000|300|--overlap-min 0.10 --overlap-max 0.70 --frames 15 --fragment-voxel 0.02
synth_train5|indoor|8484|4000|300|--overlap-min 0.10 --overlap-max 0.30 --frames 40 --fragment-voxel 0.02
synth_train6|indoor|8585|5000|250|--overlap-min 0.10 --overlap-max 0.30 $thick
synth_train6|indoor|8585|5250|150|--overlap-min 0.30 --overlap-max 0.70 $thick
synth_train7|indoor|8686|6000|250|--overlap-min 0.10 --overlap-max 0.35 $dense
synth_train7|indoor|8686|6250|150|--overlap-min 0.35 --overlap-max 0.70 $dense
synth_train9|indoor|8787|9000|150|--overlap-min 0.10 --overlap-max 0.35 $dense --rotation none --wall-detail 1.5
synth_train9|indoor|8787|9500|150|--overlap-min 0.30 --overlap-max 0.70 $dense --rotation none --wall-detail 1.5
synth_val_smooth|indoor|7272|0|24|--overlap-min 0.10 --overlap-max 0.30 $smooth
synth_train10|indoor|8989|10000|160|--overlap-min 0.10 --overlap-max 0.35 $smooth
synth_train10|indoor|8989|10500|100|--overlap-min 0.35 --overlap-max 0.70 $smooth
synth_outdoor|outdoor|6060|0|240|
synth_outdoor_val|outdoor|7070|0|8|
synth_outdoor_far|outdoor|6161|0|240|--overlap-min 0.25 --overlap-max 0.6
synth_outdoor_far_val|outdoor|7373|0|8|--overlap-min 0.25 --overlap-max 0.6
synth_object|object|9191|0|400|
synth_object_val|object|9292|0|12|
synth_object2|object|9595|0|401|
synth_object3|object|9696|0|800|"

if [ "$list" -eq 1 ] || [ ${#pools[@]} -eq 0 ]; then
  echo "$specs" | awk -F'|' '{printf "%-22s %-7s seed %-5s pairs %4d from %5d  %s\n", $1, $2, $3, $5, $4, $6}'
  [ ${#pools[@]} -eq 0 ] && echo "(name pools to write them)"
  exit 0
fi
[ -x "$synth" ] || { echo "igasa_synth not found at $synth (build it: ninja -C build igasa_synth_app)" >&2; exit 1; }

want=()
for p in "${pools[@]}"; do
  case "$p" in
    indoor) want+=(synth_val_lowov synth_train2 synth_train3 synth_train7 synth_train9) ;;
    lineage) want+=(synth_train4 synth_train5 synth_train6) ;;
    smooth) want+=(synth_val_smooth synth_train10) ;;
    outdoor) want+=(synth_outdoor synth_outdoor_val synth_outdoor_far synth_outdoor_far_val) ;;
    object) want+=(synth_object synth_object_val synth_object2 synth_object3) ;;
    *) echo "$specs" | cut -d'|' -f1 | grep -qx "$p" || { echo "unknown pool: $p (--list)" >&2; exit 1; }
       want+=("$p") ;;
  esac
done

# One line per chunk: pool kind seed first pairs flags, in the order named (the groups name their held-out pool
# first, so a run can start before the training pools are complete).
tasks="$(mktemp)"
trap 'rm -f "$tasks"' EXIT
for p in "${want[@]}"; do
  while IFS='|' read -r name kind seed first pairs extra; do
    [ "$name" = "$p" ] || continue
    for ((s = first; s < first + pairs; s += chunk)); do
      n=$(( first + pairs - s < chunk ? first + pairs - s : chunk ))
      done_all=1
      for ((i = s; i < s + n; i++)); do
        [ -f "$here/data_cache/$name/$(printf '%06d' "$i")/gt.txt" ] || { done_all=0; break; }
      done
      [ "$done_all" -eq 1 ] || echo "$name $kind $seed $s $n${extra:+ $extra}" >> "$tasks"
    done
  done <<< "$specs"
done
total=$(wc -l < "$tasks")
echo "$total chunks to write with $jobs jobs"
[ "$total" -gt 0 ] || exit 0
export synth here
# shellcheck disable=SC2016
xargs -P "$jobs" -L 1 bash -c '
  name=$0 kind=$1 seed=$2 first=$3 pairs=$4; shift 4
  "$synth" --kind "$kind" --pairs "$pairs" --seed "$seed" --first "$first" "$@" --threads 1 --quiet \
    --out "$here/data_cache/$name" && echo "$(date +%T) $name $first-$((first + pairs - 1))"' < "$tasks"
