#!/usr/bin/env bash
# Builds the libFuzzer targets (tests/fuzz) with clang in build-fuzz and runs
# each for SECONDS_PER_TARGET seconds (default 30). Fails on any crash, hang
# (an input taking > 10 s), out-of-memory (> 2 GB) or sanitizer report; the
# offending input is left in build-fuzz/fuzz-artifacts/. Prints executions
# per target.
#
#   scripts/fuzz.sh [SECONDS_PER_TARGET] [TARGET...]     e.g. scripts/fuzz.sh 600 vo ins
#
# Environment: BIPM_FUZZ_BUILD (build folder, default build-fuzz; an already
# configured one with BIPM_FUZZ=ON is reused as it is, e.g. scripts/test.sh's
# build-fuzz), BIPM_FUZZ_PARALLEL (targets run at the same time,
# default 1), BIPM_JOBS (build jobs, default 2).
#
# Seed corpora are made at run time (never committed) from the SDK reference
# files (../shared/robotcar-sdk-reference, when present) and from a
# `bipm synth --preset test` traversal (needs a built bipm: $BIPM_EXE or
# build-rel/apps/bipm or build/apps/bipm). Corpora persist in
# build-fuzz/fuzz-corpus/ and grow from run to run.
set -euo pipefail

SECONDS_PER_TARGET=${1:-30}
shift || true
ROOT=$(cd "$(dirname "$0")/.." && pwd)
BUILD=${BIPM_FUZZ_BUILD:-$ROOT/build-fuzz}
JOBS=${BIPM_JOBS:-2}
ALL_TARGETS=(timestamps vo ins gps extrinsics sdk_model lut calibration tags pair_record image)
if [[ $# -gt 0 ]]; then TARGETS=("$@"); else TARGETS=("${ALL_TARGETS[@]}"); fi

PARALLEL=${BIPM_FUZZ_PARALLEL:-1}
if ! grep -qs '^BIPM_FUZZ:BOOL=ON' "$BUILD/CMakeCache.txt"; then
  cmake -S "$ROOT" -B "$BUILD" -G Ninja -DCMAKE_CXX_COMPILER=clang++ \
    -DCMAKE_BUILD_TYPE=RelWithDebInfo -DBIPM_FUZZ=ON -DBIPM_BUILD_TESTS=OFF >/dev/null
fi
ninja -C "$BUILD" -j"$JOBS" $(printf 'fuzz_%s ' "${TARGETS[@]}")

CORPUS=$BUILD/fuzz-corpus
ARTIFACTS=$BUILD/fuzz-artifacts
LOGS=$BUILD/fuzz-logs
mkdir -p "$CORPUS" "$ARTIFACTS" "$LOGS"
for t in "${ALL_TARGETS[@]}"; do mkdir -p "$CORPUS/$t"; done

# --- seeds -------------------------------------------------------------------
seed() {  # seed TARGET NAME < bytes
  cat >"$CORPUS/$1/seed_$2"
}
SDK=$ROOT/../shared/robotcar-sdk-reference
if [[ -d $SDK ]]; then
  for f in "$SDK"/extrinsics/*.txt; do seed extrinsics "$(basename "$f")" <"$f"; done
  for f in "$SDK"/models/*.txt; do seed sdk_model "$(basename "$f")" <"$f"; done
  n=0
  for f in "$SDK"/tags/*.yaml; do  # first byte odd = tags file
    { printf '\x01'; cat "$f"; } | seed tags "$(basename "$f")"
    n=$((n + 1)); [[ $n -ge 20 ]] && break
  done
  { printf '\x00'; echo "traversal,reason"; ls "$SDK"/tags | head -5 | sed 's/\.yaml$/,"tags: overcast"/'; } |
    seed tags selection.csv
fi
{ printf '\x00'; printf '# list\n2014-11-25-09-18-32\n\n2015-02-03-08-45-10\n'; } | seed tags plain_list.txt
for f in "$ROOT"/calib/*/*.yaml; do
  [[ -f $f ]] && seed calibration "$(basename "$(dirname "$f")")_$(basename "$f")" <"$f"
done
printf '%s' '{"id":"t_1418381798000000","traversal":"t","timestamp":1418381798000000,"frame_index":0,"split":"train","status":"ok","reason":"","frames_considered":12,"frames_used":9,"frames_missing":1,"coverage":0.912345,"mean_density":3.250000,"has_position":true,"latitude":51.752488422,"longitude":-1.257755692,"tile":"30U_5734_620","hash":"0123abcd","files":["images/t_1418381798000000.png","labels/t_1418381798000000.png"]}' |
  seed pair_record ok.json

BIPM=${BIPM_EXE:-}
for candidate in "$ROOT/build-rel/apps/bipm" "$ROOT/build/apps/bipm"; do
  if [[ -z $BIPM && -x $candidate ]]; then BIPM=$candidate; fi
done
SYNTH=$BUILD/fuzz-synth
if [[ ! -f $SYNTH/vo/vo.csv && -n $BIPM ]]; then
  rm -rf "$SYNTH"
  "$BIPM" synth --out "$SYNTH" --preset test --frames 8 >/dev/null 2>&1 || rm -rf "$SYNTH"
fi
if [[ -f $SYNTH/vo/vo.csv ]]; then
  seed timestamps stereo.timestamps <"$SYNTH/stereo.timestamps"
  head -n 20 "$SYNTH/vo/vo.csv" | seed vo vo.csv
  head -n 20 "$SYNTH/gps/ins.csv" | seed ins ins.csv
  head -n 20 "$SYNTH/gps/gps.csv" | seed gps gps.csv
  for f in "$SYNTH"/extrinsics/*.txt; do seed extrinsics "synth_$(basename "$f")" <"$f"; done
  for f in "$SYNTH"/models/*.txt; do seed sdk_model "synth_$(basename "$f")" <"$f"; done
  lut=$(ls "$SYNTH"/models/*_distortion_lut.bin | head -n 1)
  # 4x2 image (little-endian uint16 width, height), then 2*8 doubles.
  { printf '\x04\x00\x02\x00'; head -c 128 "$lut"; } | seed lut lut_4x2.bin
  png=$(ls "$SYNTH"/stereo/centre/*.png | head -n 1)
  seed image synth.png <"$png"
else
  echo "fuzz.sh: no bipm executable found; seeding without a synth traversal" >&2
fi
# A tiny valid 8-bit grey PNG (4x2), so the image target starts small.
python3 - "$CORPUS/image/seed_tiny.png" <<'PY'
import struct, sys, zlib
w, h = 4, 2
raw = b"".join(b"\x00" + bytes(range(r * w, r * w + w)) for r in range(h))
def chunk(t, d):
    return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d))
png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0))
png += chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b"")
open(sys.argv[1], "wb").write(png)
PY
printf '1418381798000000 1\n1418381798062500 1\n' | seed timestamps small.timestamps
printf '0 0 0 0 0 0\n' | seed extrinsics zeros.txt

# --- runs --------------------------------------------------------------------
# PARALLEL targets at a time; every target runs for the same time, so in batches.
# Each fuzzer's scratch folder is /dev/shm/bipm_fuzz_<pid> (fuzz_util.h): only
# our own are removed, other fuzz runs may be going on.
status=0
declare -A PIDS
start_target() {
  "$BUILD/tests/fuzz/fuzz_$1" "$CORPUS/$1" -max_total_time="$SECONDS_PER_TARGET" -timeout=10 \
    -rss_limit_mb=2048 -print_final_stats=1 -artifact_prefix="$ARTIFACTS/$1-" \
    >"$LOGS/$1.log" 2>&1 &
  PIDS[$1]=$!
}
finish_target() {
  local t=$1 log=$LOGS/$1.log rc=0
  wait "${PIDS[$t]}" || rc=$?
  rm -rf "/dev/shm/bipm_fuzz_${PIDS[$t]}" 2>/dev/null || true
  local execs rate
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -n 1)
  rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -n 1)
  if [[ $rc -ne 0 ]] || grep -qE 'ERROR: (AddressSanitizer|libFuzzer)|runtime error:' "$log"; then
    printf '%-14s %12s %10s %s\n' "$t" "${execs:-?}" "${rate:-?}" "FAILED (rc $rc, see $log)"
    grep -E 'ERROR|runtime error|==ERROR|SUMMARY|Test unit written' "$log" | head -n 5 >&2 || true
    status=1
  else
    printf '%-14s %12s %10s %s\n' "$t" "${execs:-?}" "${rate:-?}" ok
  fi
}
printf '%-14s %12s %10s %s\n' target executions exec/s result
for ((i = 0; i < ${#TARGETS[@]}; i += PARALLEL)); do
  batch=("${TARGETS[@]:i:PARALLEL}")
  for t in "${batch[@]}"; do start_target "$t"; done
  for t in "${batch[@]}"; do finish_target "$t"; done
done
exit $status
