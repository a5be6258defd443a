#!/usr/bin/env bash
# scripts/train_cpu.sh --quick end to end (issue 18): drives, pairs, the
# in-house perceptual network, training, export, `bipm eval`, the band table
# and the curves; then a second run with the same data options, which keeps
# the data. Usage: train_cpu_quick_test.sh SOURCE_DIR OUT_DIR (BIPM, PYTHON
# in the environment).
set -euo pipefail
src=$1 out=$2
rm -rf "$out" "$out.log"
fail() { echo "FAIL: $*"; cat "$out.log"; exit 1; }
THREADS=1 bash "$src/scripts/train_cpu.sh" --quick --percep 1 --out "$out" >"$out.log" 2>&1 ||
  fail "train_cpu.sh --quick --percep 1"
for f in dataset/.complete percep.pt run/latest.pt run/losses.csv run/validation.csv ist.onnx \
  eval/bands.csv eval/report.html curves/index.html; do
  [ -s "$out/$f" ] || fail "$f not written"
done
[ "$(grep -cE '^(met|MISSED) ' "$out/result.txt")" = 4 ] || fail "result.txt lacks the 4 target lines"
# The perceptual term was on: G_VGG > 0 in the first logged iteration.
awk -F, 'NR == 1 { for (i = 1; i <= NF; ++i) if ($i == "G_VGG") c = i }
         NR == 2 { exit !($c > 0) }' "$out/run/losses.csv" || fail "G_VGG is 0 with --percep 1"
THREADS=1 bash "$src/scripts/train_cpu.sh" --quick --out "$out" >"$out.log" 2>&1 || fail "second run"
grep -q "^=== data: kept" "$out.log" || fail "the second run rebuilt the data"
echo "train_cpu.sh --quick: ok"
