#!/usr/bin/env bash
# The README's main command: the whole pipeline on a synthetic traversal.
#   synth -> info -> calibrate (from a deliberately wrong initial plane)
#   -> pairs (stitched labels) -> train a tiny generator (CPU, a few
#   iterations) -> export ONNX -> eval -> HTML report.
# Installs the Debian packages and builds first when needed.
# Environment: DEMO_OUT (default demo_out), DEMO_PRESET (demo|test, default
# demo), BUILD_DIR (default build), PYTHON (default /usr/bin/python3, the
# interpreter that has Debian's python3-torch), THREADS (default 0 = all).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
OUT="${DEMO_OUT:-demo_out}"
PRESET="${DEMO_PRESET:-demo}"
BUILD_DIR="${BUILD_DIR:-build}"
PYTHON="${PYTHON:-/usr/bin/python3}"
THREADS="${THREADS:-0}"
step() { printf '\n=== %s\n' "$*"; }

step "install packages and build"
bash scripts/install_deps.sh
cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
cmake --build "$BUILD_DIR" -j "$(nproc)" --target bipm
BIPM=("$ROOT/$BUILD_DIR/apps/bipm" --threads "$THREADS")

rm -rf "$OUT"
mkdir -p "$OUT"
TRAV="$OUT/traversal"
CALIB_TRUE="calib/synth/$PRESET.yaml"

step "bipm synth: render a $PRESET traversal with ground truth"
time "${BIPM[@]}" synth --out "$TRAV" --preset "$PRESET"

step "bipm info: what is in the traversal"
"${BIPM[@]}" info "$TRAV"

step "bipm calibrate: refine a road plane that is 0.15 m and 2 degrees off"
# Start from the true plane of the synth defaults, perturbed.
python_perturb='
import re, sys, math
text = open(sys.argv[1]).read()
def shift(key, delta):
    global text
    block = text.index("\nroad_plane:")
    m = re.compile(r"(\n  %s: )([-0-9.eE]+)" % key).search(text, block)
    text = text[:m.start(2)] + repr(float(m.group(2)) + delta) + text[m.end(2):]
shift("height", 0.15); shift("pitch", math.radians(2.0)); shift("roll", math.radians(-2.0))
open(sys.argv[2], "w").write(text)'
"$PYTHON" -c "$python_perturb" "$CALIB_TRUE" "$OUT/initial.yaml"
# Relative paths in the copied file must still resolve: the synth calibration
# uses the traversal's own models/, so nothing else changes.
time "${BIPM[@]}" calibrate "$TRAV" --calib "$OUT/initial.yaml" --out "$OUT/refined.yaml"
echo "true plane:    $(tr '\n' ' ' < "$TRAV/gt/road_plane.yaml")"

step "bipm ipm --print-homography"
"${BIPM[@]}" ipm "$TRAV" --calib "$OUT/refined.yaml" --print-homography

step "bipm pairs: stitched labels from future frames, VO refined on the road"
# The demo preset's VO carries realistic error (0.5 % scale, 1 mm and
# 0.01 deg per frame): a view 25 m on would land 2-3 cells off. Each view is
# aligned photometrically before it is fused (--poses refined); the summary
# prints how far the views were moved.
STRIDE=8
[ "$PRESET" = test ] && STRIDE=2
time "${BIPM[@]}" pairs "$TRAV" --calib "$OUT/refined.yaml" --out "$OUT/dataset" \
  --stride "$STRIDE" --splits train=0.7,test=0.3 --poses refined

step "train a tiny Incremental Spatial Transformer generator (CPU smoke run)"
# A real run trains 200 epochs on a GPU with VGG16 weights (README, Generator).
time "$PYTHON" scripts/ist_gan/train.py --dataset "$OUT/dataset" --out "$OUT/run" \
  --untrained-vgg --ngf 4 --max-iters 8 --epochs 1 --decay-epochs 0 --num-d 1
"$PYTHON" scripts/ist_gan/export_onnx.py --checkpoint "$OUT/run/latest.pt" --out "$OUT/ist.onnx"

step "bipm eval: generator vs homography IPM vs stitched label vs ground truth"
time "${BIPM[@]}" eval --model "$OUT/ist.onnx" --dataset "$OUT/dataset" --split test --out "$OUT/eval"

step "done"
echo "report:  $OUT/eval/report.html"
echo "dataset: $OUT/dataset (manifest.csv, dataset.yaml, labels.geojson)"
