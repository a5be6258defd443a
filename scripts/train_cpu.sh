#!/usr/bin/env bash
# The CPU recipe end to end (issue 18): synthetic drives -> pairs -> train the
# Incremental Spatial Transformer GAN (scripts/ist_gan/recipes/cpu_small.yaml)
# -> export ONNX -> bipm eval on held-out drives -> near/far band table and
# curves.
#
# Data: every drive is a `bipm synth` traversal (test preset, 320x240) with
# its own seed and its own road (curve radius, heading, lane width, asphalt,
# texture, random traffic: all drawn from the seed). All labels of the
# training seeds go to the train split, all labels of the validation seeds to
# val (curves only) and all labels of the held-out seeds to test: no frame of a
# training drive is ever evaluated.
#
#   scripts/train_cpu.sh                 # full run: 24 train + 1 val + 3 test drives,
#                                        # training stops after 40 minutes at most
#   scripts/train_cpu.sh --quick         # the whole chain in a few minutes (tiny model)
#   scripts/train_cpu.sh --resume        # continue an interrupted run
#   scripts/train_cpu.sh --out DIR --max-minutes 20 -- --lambda-grad 0   # extra train.py flags
#
# Options:
#   --out DIR            output directory (default out/train_cpu, --quick: out/train_cpu_quick)
#                        (its dataset is kept when built with the same data options)
#   --quick              3 tiny drives (1 train, 1 val, 1 test) of 16 frames, a tiny model, 2 epochs
#   --train-seeds LIST   comma-separated seeds of the training drives (default 1-24)
#   --val-seeds LIST     validation drives (default 201)
#   --test-seeds LIST    held-out drives (default 101,102,103)
#   --frames N           frames per training drive (default 64; val/test drives: --test-frames, 48)
#   --stride N           a label every N frames (default 2)
#   --recipe FILE        train.py recipe (default scripts/ist_gan/recipes/cpu_small.yaml)
#   --max-minutes M      training time budget (default: the recipe's, 40)
#   --a-size W H         front image size of the pairs (bipm pairs --a-size; default 320 240,
#                        the raw size: at half of it, 160x112, the generator stays 2 dB below
#                        the IPM in the far band, docs/generator.md)
#   --percep W           train the in-house perceptual network first (scripts/ist_gan/perceptual.py,
#                        a paint finder on the training drives) and use it in place of VGG16 with
#                        weight W (train.py --percep-net OUT/percep.pt --lambda-vgg W)
#   --resume             continue training from OUT/run/latest.pt (data kept as for --out)
#   -- ARGS              the rest goes to train.py
# Environment: BIPM (default build/apps/bipm), PYTHON (default /usr/bin/python3,
# the interpreter with Debian's python3-torch), THREADS (bipm --threads,
# default 2).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
BIPM="${BIPM:-$ROOT/build/apps/bipm}"
PYTHON="${PYTHON:-/usr/bin/python3}"
THREADS="${THREADS:-2}"
QUICK=0
RESUME=0
OUT=""
TRAIN_SEEDS=$(seq -s, 1 24)
VAL_SEEDS="201"
TEST_SEEDS="101,102,103"
FRAMES=64
TEST_FRAMES=48
STRIDE=2
RECIPE="$ROOT/scripts/ist_gan/recipes/cpu_small.yaml"
MAX_MINUTES=""
A_SIZE=(--a-size 320 240)
PERCEP=""
EXTRA=()
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) QUICK=1 ;;
    --resume) RESUME=1 ;;
    --out) OUT="$2"; shift ;;
    --train-seeds) TRAIN_SEEDS="$2"; shift ;;
    --val-seeds) VAL_SEEDS="$2"; shift ;;
    --test-seeds) TEST_SEEDS="$2"; shift ;;
    --frames) FRAMES="$2"; shift ;;
    --test-frames) TEST_FRAMES="$2"; shift ;;
    --stride) STRIDE="$2"; shift ;;
    --recipe) RECIPE="$2"; shift ;;
    --max-minutes) MAX_MINUTES="$2"; shift ;;
    --a-size) A_SIZE=(--a-size "$2" "$3"); shift 2 ;;
    --percep) PERCEP="$2"; shift ;;
    --) shift; EXTRA=("$@"); break ;;
    -h|--help) sed -n '2,41p' "$0"; exit 0 ;;
    *) echo "train_cpu.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
  esac
  shift
done
if [ "$QUICK" = 1 ]; then
  OUT="${OUT:-out/train_cpu_quick}"
  TRAIN_SEEDS=1 VAL_SEEDS=201 TEST_SEEDS=101 FRAMES=16 TEST_FRAMES=16
fi
OUT="${OUT:-out/train_cpu}"
[ -x "$BIPM" ] || { echo "train_cpu.sh: $BIPM not found: build first (README) or set BIPM" >&2; exit 1; }
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
step() { printf '\n=== %s\n' "$*"; }
T_START=$(date +%s)

# One synth config per seed: the road and traffic drawn from the seed.
synth_config() {  # SEED FRAMES OUT.yaml
  "$PYTHON" - "$@" <<'PY'
import math, random, sys, yaml
seed, frames, out = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
r = random.Random(7919 * seed + 1)
cfg = {"preset": "test", "seed": seed, "drive": {"frames": frames},
       "road": {"start_heading": r.uniform(-math.pi, math.pi), "curve_radius": r.uniform(40, 250),
                "lane_width": r.uniform(3.0, 4.0), "asphalt_albedo": r.uniform(0.2, 0.4),
                "texture_contrast": r.uniform(0.2, 0.5)},
       "objects": {"traffic": "random", "count": r.randint(0, 4)}}
with open(out, "w") as f:
    yaml.safe_dump(cfg, f, sort_keys=False)
PY
}

# Renders the drives of SEEDS and builds their pairs into OUT/pairs_SPLIT/
# with every label in SPLIT.
make_split() {  # SPLIT SEEDS FRAMES
  local split=$1 seeds=$2 frames=$3 travs=() seed
  for seed in ${seeds//,/ }; do
    local trav="$OUT/drives/${split}_s$seed"
    if [ ! -f "$trav/synth.yaml" ]; then
      synth_config "$seed" "$frames" "$OUT/drives/${split}_s$seed.yaml"
      rm -rf "$trav"
      "$BIPM" --threads "$THREADS" synth --config "$OUT/drives/${split}_s$seed.yaml" --out "$trav" >/dev/null
    fi
    travs+=("$trav")
  done
  "$BIPM" --threads "$THREADS" pairs "${travs[@]}" --calib calib/synth/test.yaml \
    --out "$OUT/pairs_$split" --stride "$STRIDE" --splits "$split=1" --no-progress \
    ${A_SIZE[@]+"${A_SIZE[@]}"} | tail -1
}

DATASET="$OUT/dataset"
# The data's parameters: a dataset built with the same ones is kept, so a
# second run in OUT with other train.py flags skips the data step.
DATA_STAMP="seeds $TRAIN_SEEDS / $VAL_SEEDS / $TEST_SEEDS, frames $FRAMES / $TEST_FRAMES, stride $STRIDE, ${A_SIZE[*]}"
if [ -f "$DATASET/.complete" ] && [ "$(cat "$DATASET/.complete")" = "$DATA_STAMP" ]; then
  step "data: kept $DATASET ($DATA_STAMP)"
else
  step "bipm synth + bipm pairs: train seeds $TRAIN_SEEDS, val seeds $VAL_SEEDS, held-out test seeds $TEST_SEEDS"
  mkdir -p "$OUT/drives"
  make_split train "$TRAIN_SEEDS" "$FRAMES"
  make_split val "$VAL_SEEDS" "$TEST_FRAMES"
  make_split test "$TEST_SEEDS" "$TEST_FRAMES"
  # One dataset root: the three pairs outputs share the grid, the image sizes
  # and the homography (same calibration), checked here.
  rm -rf "$DATASET"
  mkdir -p "$DATASET"
  "$PYTHON" - "$OUT" <<'PY'
import sys, yaml
out = sys.argv[1]
docs = {s: yaml.safe_load(open(f"{out}/pairs_{s}/dataset.yaml")) for s in ("train", "val", "test")}
for s, d in docs.items():
    for key in ("front_image", "bev", "bev_from_front"):
        if d[key] != docs["train"][key]:
            sys.exit(f"pairs_{s}/dataset.yaml: {key} differs from pairs_train's")
PY
  cp "$OUT/pairs_train/dataset.yaml" "$DATASET/dataset.yaml"
  for split in train val test; do
    for d in "$OUT/pairs_$split/${split}_"*; do cp -r "$d" "$DATASET/"; done
  done
  echo "$DATA_STAMP" >"$DATASET/.complete"
fi
for split in train val test; do
  echo "$split: $(ls "$DATASET/${split}_A" | wc -l) pairs"
done

TRAIN_ARGS=(--recipe "$RECIPE" --dataset "$DATASET" --out "$OUT/run")
if [ -n "$PERCEP" ]; then
  if [ "$RESUME" = 1 ] && [ -f "$OUT/percep.pt" ]; then
    step "in-house perceptual network: kept $OUT/percep.pt"
  else
    step "in-house perceptual network (paint finder on the train split)"
    PERCEP_ARGS=(--dataset "$DATASET" --out "$OUT/percep.pt" --val-split val --threads 2)
    [ "$QUICK" = 1 ] && PERCEP_ARGS+=(--epochs 1 --width 4)
    T0=$(date +%s)
    "$PYTHON" scripts/ist_gan/perceptual.py "${PERCEP_ARGS[@]}"
    echo "perceptual network: $(( $(date +%s) - T0 )) s"
  fi
  TRAIN_ARGS+=(--percep-net "$OUT/percep.pt" --lambda-vgg "$PERCEP")
fi

step "train (recipe $(basename "$RECIPE"))"
[ -n "$MAX_MINUTES" ] && TRAIN_ARGS+=(--max-minutes "$MAX_MINUTES")
[ "$QUICK" = 1 ] && TRAIN_ARGS+=(--ngf 4 --ndf 8 --loc-channels 8 --epochs 2 --decay-epochs 1 --max-iters 30
  --val-max 4)
[ "$RESUME" = 1 ] && TRAIN_ARGS+=(--resume)
T0=$(date +%s)
"$PYTHON" scripts/ist_gan/train.py "${TRAIN_ARGS[@]}" ${EXTRA[@]+"${EXTRA[@]}"}
TRAIN_S=$(( $(date +%s) - T0 ))

step "export ONNX"
"$PYTHON" -W ignore scripts/ist_gan/export_onnx.py --checkpoint "$OUT/run/latest.pt" --out "$OUT/ist.onnx" | tail -1

step "bipm eval on the held-out drives (test split)"
rm -rf "$OUT/eval"
"$BIPM" --threads "$THREADS" eval --model "$OUT/ist.onnx" --dataset "$DATASET" --split test \
  --out "$OUT/eval" --bands 4

step "curves"
"$PYTHON" scripts/ist_gan/plot_curves.py --run "$OUT/run" --eval "$OUT/eval" --out "$OUT/curves"

step "result: held-out drives (seeds $TEST_SEEDS), generator vs homography IPM"
"$PYTHON" scripts/ist_gan/eval_table.py "$OUT/eval" | tee "$OUT/result.txt"
echo "training: ${TRAIN_S} s of wall time (this run), total $(( $(date +%s) - T_START )) s"
echo "curves:   $OUT/curves/index.html"
echo "report:   $OUT/eval/report.html"
