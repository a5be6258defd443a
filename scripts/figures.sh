#!/usr/bin/env bash
# Re-measures the figures that the README and docs quote and rewrites their
# blocks (between <!-- figures:NAME --> and <!-- /figures:NAME -->), each
# stamped with the commit, machine and command (scripts/figures.py).
#
#   scripts/figures.sh                    # every job (hours on 2 cores)
#   scripts/figures.sh --only demo,window # some of them
#   scripts/figures.sh --list
#
# Jobs (what they run; the blocks they write):
#   label-quality  label_quality.sh, seed 2, 640x480 + 1280x960, clean + jitter,
#                  policies latest, robust, fused            (README, docs/label_quality.md)
#   traffic        label_quality.sh, unseen random-traffic seeds 41-50, 640x480,
#                  latest + robust                          (README, docs/label_quality.md)
#   window         label_quality.sh --far-edge 20 and 40, seeds 1, 5, 15, 48
#                  (3-15 m/s), clean + jitter: default window vs unlimited   (docs/pairs.md)
#   demo           scripts/demo.sh, timed                   (README)
#   speed          scripts/bench/speed.py: synth, ipm, bipm bench (both floors),
#                  the SDK-style peer, calibrate, eval      (README, docs/pairs.md)
#   vo-refine      scripts/bench/vo_refine.py, 640x480 seeds 1-2 and 1280x960 seed 1,
#                  VO levels mild, realistic, strong, glitch; issue 16's targets  (docs/pairs.md)
# Other figures of the docs name their own scripts (docs/demosaic.md:
# scripts/bench/demosaic.sh) and the commit they were measured at, or are
# marked as history.
#
# Environment: BIPM (default build/apps/bipm), WORK (default out/figures),
# THREADS (default 2), BUILD_DIR (for the demo, default build).
# Run it on a quiet machine; the quality figures do not depend on the load.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
BIPM=$(realpath "${BIPM:-build/apps/bipm}")
WORK=$(realpath -m "${WORK:-out/figures}")
THREADS=${THREADS:-2}
ALL=(label-quality traffic window demo speed vo-refine)
ONLY=("${ALL[@]}")
UPDATE=1
while [ $# -gt 0 ]; do
  case "$1" in
    --only) IFS=, read -r -a ONLY <<< "$2"; shift 2 ;;
    --list) printf '%s\n' "${ALL[@]}"; exit 0 ;;
    --no-update) UPDATE=0; shift ;;
    *) echo "figures.sh: unknown argument $1 (see the header)" >&2; exit 2 ;;
  esac
done
for job in "${ONLY[@]}"; do
  [[ " ${ALL[*]} " == *" $job "* ]] || { echo "figures.sh: no job '$job' (--list)" >&2; exit 2; }
done
BLOCKS="$WORK/blocks"
mkdir -p "$BLOCKS"
LQ=(scripts/bench/label_quality.sh --threads "$THREADS")
block() {  # block NAME RUN_DIR COMMAND
  FIGURES_COMMAND="$3" /usr/bin/python3 scripts/figures.py block "$1" "$2" > "$BLOCKS/$1.md.tmp"
  mv "$BLOCKS/$1.md.tmp" "$BLOCKS/$1.md"
}

job_label-quality() {
  local args=(--seed-list 2 --resolutions 640x480,1280x960 --variants clean,jitter
              --policies latest,robust,fused --out "$WORK/label-quality")
  BIPM="$BIPM" "${LQ[@]}" "${args[@]}" > "$WORK/label-quality.log" 2>&1
  block label-quality "$WORK/label-quality" "scripts/bench/label_quality.sh ${args[*]:0:8}"
  block label-quality-report "$WORK/label-quality" "scripts/bench/label_quality.sh ${args[*]:0:8}"
}

job_traffic() {
  local args=(--seed-list 41,42,43,44,45,46,47,48,49,50 --resolutions 640x480 --variants traffic
              --policies latest,robust --no-window-row --out "$WORK/traffic")
  BIPM="$BIPM" "${LQ[@]}" "${args[@]}" > "$WORK/traffic.log" 2>&1
  block traffic "$WORK/traffic" "scripts/bench/label_quality.sh ${args[*]:0:9}"
  block traffic-report "$WORK/traffic" "scripts/bench/label_quality.sh ${args[*]:0:9}"
}

job_window() {
  local fe
  for fe in 20 40; do
    BIPM="$BIPM" "${LQ[@]}" --seed-list 1,5,15,48 --resolutions 640x480 --variants clean,jitter \
      --policies robust --extra 'mm50:--min-motion 0.5' --labels 4 --far-edge "$fe" \
      --out "$WORK/window/fe$fe" > "$WORK/window-$fe.log" 2>&1
  done
  block window "$WORK/window" "scripts/bench/label_quality.sh --seed-list 1,5,15,48 --resolutions \
640x480 --variants clean,jitter --policies robust --extra 'mm50:--min-motion 0.5' --labels 4 --far-edge 20|40"
}

job_demo() {
  local start end
  start=$(date +%s)
  BUILD_DIR="${BUILD_DIR:-build}" DEMO_OUT="$WORK/demo" scripts/demo.sh > "$WORK/demo.log" 2>&1
  end=$(date +%s)
  echo $((end - start)) > "$WORK/demo/wall_seconds"
  # The problem the demo's --poses refined cures: the same labels on VO alone.
  local bipm="${BUILD_DIR:-build}/apps/bipm"
  "$bipm" --threads "$THREADS" pairs "$WORK/demo/traversal" --calib "$WORK/demo/refined.yaml" \
    --out "$WORK/demo/vo/dataset" --stride 8 --splits train=0.7,test=0.3 --poses vo >> "$WORK/demo.log" 2>&1
  "$bipm" --threads "$THREADS" eval --model "$WORK/demo/ist.onnx" --dataset "$WORK/demo/vo/dataset" \
    --split test --out "$WORK/demo/vo/eval" >> "$WORK/demo.log" 2>&1
  block demo "$WORK/demo" "scripts/demo.sh, then the labels again with --poses vo"
}

job_speed() {
  # Timings: run it alone on the machine (speed.py runs its steps one by one).
  rm -rf "$WORK/speed"
  /usr/bin/python3 scripts/bench/speed.py --bipm "$BIPM" --out "$WORK/speed" --threads "$THREADS" \
    > "$WORK/speed.log" 2>&1
  local b
  for b in speed speed-bench speed-peer; do
    block "$b" "$WORK/speed" "scripts/bench/speed.py --threads $THREADS"
  done
}

job_vo-refine() {
  local dir="$WORK/vo-refine" levels=(--levels mild,realistic,strong,glitch --labels 3 --threads "$THREADS")
  mkdir -p "$dir"
  BIPM="$BIPM" /usr/bin/python3 scripts/bench/vo_refine.py --seed-list 1,2 --resolutions 640x480 \
    "${levels[@]}" --out "$dir/work640" > "$dir/640x480.md" 2> "$WORK/vo-refine-640.log"
  BIPM="$BIPM" /usr/bin/python3 scripts/bench/vo_refine.py --seed-list 1 --resolutions 1280x960 \
    "${levels[@]}" --out "$dir/work1280" > "$dir/1280x960.md" 2> "$WORK/vo-refine-1280.log"
  block vo-refine "$dir" "scripts/bench/vo_refine.py --seed-list 1,2 --resolutions 640x480 \
--levels mild,realistic,strong,glitch --labels 3; the same with --seed-list 1 --resolutions 1280x960"
}

for job in "${ONLY[@]}"; do
  echo "figures: $job ($(date -u +%H:%M:%S))" >&2
  "job_$job"
done
if [ "$UPDATE" = 1 ]; then
  /usr/bin/python3 scripts/figures.py update "$BLOCKS" README.md docs/*.md
fi
echo "figures: blocks in $BLOCKS" >&2
