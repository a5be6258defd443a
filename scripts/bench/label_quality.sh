#!/usr/bin/env bash
# Label-quality benchmark (issue 15 item 5): random synthetic traversals,
# bipm pairs (default, every policy, unlimited window) and bipm ipm against
# plain independent references (homography IPM, latest-overwrite stitcher) and
# the ground truth, per distance band. Tables go to stdout and OUTDIR/label_quality.md.
#
#   scripts/bench/label_quality.sh                 # 3 seeds x 640x480,1280x960 x clean,jitter,traffic
#   scripts/bench/label_quality.sh --quick         # 1 seed, 640x480, 4 labels (a few minutes)
#   BIPM=/path/to/bipm scripts/bench/label_quality.sh --seeds 5 --out /tmp/lq
#
# Options (all passed to label_quality.py):
#   --seeds N | --seed-list 1,4,9     seeds (default 3; --quick 1)
#   --resolutions 640x480,1280x960    raw image sizes
#   --variants clean,jitter,traffic
#   --labels N                        labels evaluated per traversal (default 6; --quick 4)
#   --label-seconds S                 drive seconds holding the labels (default 3)
#   --supersample N                   synth rays per pixel per axis (default 1)
#   --out DIR                         output directory (default out/label_quality)
#   --threads N                       bipm --threads (default nproc)
#   --keep                            keep traversals and runs under DIR/work (re-used by a later run)
#   --policies latest,robust          only these policy rows (default: all in --help)
#   --extra 'NAME:FLAGS'              an extra bipm pairs row (repeatable), e.g. 'v12:--robust-views 12'
#   --no-window-row                   skip the unlimited-window row
#   --no-window-proxy                 window check n/a if "0 = no limit" is rejected (default: widest accepted window)
#   --no-exposure-row                 also run bipm pairs --no-exposure-compensation (diagnostic)
# Environment: BIPM (default build/apps/bipm), PYTHON (default /usr/bin/python3:
# needs numpy, OpenCV, PyYAML).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
export BIPM="${BIPM:-$repo/build/apps/bipm}"
PYTHON="${PYTHON:-/usr/bin/python3}"
exec "$PYTHON" "$here/label_quality.py" "$@"
