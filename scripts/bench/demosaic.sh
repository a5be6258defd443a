#!/usr/bin/env bash
# Demosaicing by measurement (docs/demosaic.md): renders short synthetic
# traversals with their noise-free pre-mosaic images (bipm synth --gt-rgb) at
# each size and seed, then for every demosaicing method runs
#   bipm demosaic  (front images, time per frame, one thread)
#   bipm ipm       (homography IPM) + bipm synth-gt (true BEV of the same frames)
#   bipm pairs     (stitched labels, with <split>_gt)
# with a calibration that differs only in camera.demosaic, and prints the
# tables of scripts/bench/demosaic_metrics.py (PSNR computed there with
# numpy/OpenCV, independently of lib/).
#
#   scripts/bench/demosaic.sh                       # 3 seeds, 640x480 and 1280x960, 48 frames
#   SEEDS="1" SIZES="640x480" FRAMES=40 scripts/bench/demosaic.sh   # quick look
#
# Environment: BIPM (default build/apps/bipm), OUT (default /tmp/bipm_demosaic_bench),
# SEEDS, SIZES, FRAMES, METHODS, THREADS (default 2), PYTHON (default /usr/bin/python3).
set -euo pipefail
cd "$(dirname "$0")/../.."
BIPM=${BIPM:-build/apps/bipm}
OUT=${OUT:-/tmp/bipm_demosaic_bench}
SEEDS=${SEEDS:-"1 2 3"}
SIZES=${SIZES:-"640x480 1280x960"}
FRAMES=${FRAMES:-48}
METHODS=${METHODS:-"bilinear vng edge-aware malvar"}
THREADS=${THREADS:-2}
PYTHON=${PYTHON:-/usr/bin/python3}
IPM_EVERY=8      # IPM vs true BEV on every 8th frame
DEMOSAIC_EVERY=4 # front images of every 4th frame
PAIRS_STRIDE=4   # a label at every 4th frame

mkdir -p "$OUT"
for size in $SIZES; do
  w=${size%x*}
  h=${size#*x}
  for seed in $SEEDS; do
    t="$OUT/${size}_seed$seed"
    if [[ ! -f "$t/.complete" ]]; then
      rm -rf "$t"
      "$BIPM" --threads "$THREADS" --log-level warning synth --preset demo --frames "$FRAMES" \
        --width "$w" --height "$h" --seed "$seed" --gt-rgb --out "$t/traversal"
      # True BEV of the IPM frames, on the calibration's grid.
      n=0
      mkdir -p "$t/gt_bev"
      for ts in $(awk '{print $1}' "$t/traversal/stereo.timestamps"); do
        if ((n % IPM_EVERY == 0)); then
          "$BIPM" --log-level warning synth-gt "$t/traversal" --frame "$n" --out "$t/gt_bev/$ts.png" \
            --grid 4 29.6 -6.4 6.4 0.05
        fi
        n=$((n + 1))
      done
      touch "$t/.complete"
    fi
    for m in $METHODS; do
      d="$t/$m"
      [[ -f "$d/.complete" ]] && continue
      rm -rf "$d"
      mkdir -p "$d"
      # calib/synth/demo.yaml scaled to the size; only camera.demosaic differs between methods.
      "$PYTHON" - "$w" "$h" "$m" > "$d/calib.yaml" <<'PY'
import re, sys
w, h, method = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
text = open("calib/synth/demo.yaml").read()
text = re.sub(r"(?m)^  width: .*$", f"  width: {w}", text, count=1)  # camera.width
text = re.sub(r"(?m)^  height: .*$", f"  height: {h}", text, count=1)  # camera.height
text = re.sub(r"(?m)^    intrinsics: .*$", "    intrinsics: []", text)  # scaled by synth
text = re.sub(r"(?m)^  bonnet_row: .*$", f"  bonnet_row: {880 * h // 960}", text)
text = re.sub(r"(?m)^  demosaic: .*$\n", "", text)
text = re.sub(r"(?m)^(  bayer: .*)$", r"\1\n  demosaic: " + method, text)
print(text, end="")
PY
      "$BIPM" --log-level warning demosaic "$t/traversal" --calib "$d/calib.yaml" \
        --every "$DEMOSAIC_EVERY" --out "$d/front" > "$d/demosaic.txt"
      "$BIPM" --threads "$THREADS" --log-level warning ipm "$t/traversal" --calib "$d/calib.yaml" \
        --every "$IPM_EVERY" --out "$d/ipm" --no-progress
      # --poses vo: the demosaicing's effect, at the poses it was measured with
      "$BIPM" --threads "$THREADS" --log-level warning pairs "$t/traversal" --calib "$d/calib.yaml" \
        --stride "$PAIRS_STRIDE" --out "$d/pairs" --no-progress --poses vo > "$d/pairs.txt"
      touch "$d/.complete"
    done
  done
done
"$PYTHON" scripts/bench/demosaic_metrics.py "$OUT" --methods $METHODS --sizes $SIZES
# Timing on its own: the first seed, every 8th frame, each demosaiced 5 times
# (the per-frame runs above demosaic once, so allocation and cache misses of a
# fresh frame weigh more), the methods interleaved, two passes.
first_seed=${SEEDS%% *}
echo
echo "### Time per frame, one thread, --repeats 5 (seed $first_seed)"
for size in $SIZES; do
  for pass in 1 2; do
    for m in $METHODS; do
      "$BIPM" --log-level warning demosaic "$OUT/${size}_seed$first_seed/traversal" \
        --calib "$OUT/${size}_seed$first_seed/$m/calib.yaml" --every 8 --repeats 5
    done
  done
done
