#!/usr/bin/env bash
# The README's test command (CI runs it through .ci/run). Stages, in order:
#
#   deps     Debian packages (scripts/install_deps.sh)
#   release  gcc build of everything (-O2 with line tables); the whole ctest suite
#   asan     clang AddressSanitizer + UndefinedBehaviorSanitizer build
#            (-DBIPM_SANITIZE=ON, halt on the first report, UBSan without
#            recovery, LeakSanitizer on) of everything; the whole suite but
#            slurm_cluster and infer_ist_chain (see ASAN_SKIP)
#   tsan     clang ThreadSanitizer build (-DBIPM_TSAN=ON) of bipm and the tests
#            that run TBB code with several threads; those tests
#   fuzz     the libFuzzer targets, built apart in $BUILD_DIR-fuzz (their
#            coverage instrumentation would slow the asan stage's tests 3-6x),
#            each run for BIPM_FUZZ_SECONDS (default 10) seconds, two at a time
#            (scripts/fuzz.sh)
#
# The three test builds are unity builds (16 files per compiler run) that
# reuse precompiled headers (cmake/BipmHelpers.cmake): 2:21 instead of 6:53
# for the release build on 2 cores. The fuzz build is neither, so that a file
# relying on an include it only gets from the PCH or a unity neighbour fails
# there.
#
# A stage that fails does not stop the later ones; the script exits non-zero
# if any failed and ends with a table of the stages' times.
#
# Environment (for local use; CI sets none of them, so runs everything):
#   BIPM_TEST_STAGES   stages to run, e.g. "release" or "asan,tsan" (default: all)
#   BUILD_DIR          release build folder (default build); the others are
#                      $BUILD_DIR-asan, $BUILD_DIR-tsan and $BUILD_DIR-fuzz
#   BIPM_JOBS          build and ctest parallelism (default nproc)
# Extra arguments are passed to the release stage's ctest.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
BUILD_DIR="${BUILD_DIR:-build}"
ASAN_DIR="${BUILD_DIR}-asan"
TSAN_DIR="${BUILD_DIR}-tsan"
FUZZ_DIR="${BUILD_DIR}-fuzz"
JOBS="${BIPM_JOBS:-$(nproc)}"
STAGES="${BIPM_TEST_STAGES:-deps,release,asan,tsan,fuzz}"
STAGES=",${STAGES// /,},"
FUZZ_SECONDS="${BIPM_FUZZ_SECONDS:-10}"
# Left out of the asan stage: slurm_cluster (daemons around bipm processes;
# the release stage runs it) and infer_ist_chain (Python only).
ASAN_SKIP="^(slurm_cluster|infer_ist_chain)$"

# Tests that run TBB code (core/parallel) with several threads: the sampler
# and IPM (bev, bev_ipm), rendering (synth), the photometric calibration
# (calib), traversal inspection (robotcar), the pairs pipeline with its frame
# cache (dataset, pairs, pairs_units) and every command end to end
# (reliability). Left out: infer (its TBB code, eval's pipeline, runs here
# through reliability's EvalFaults; the rest is inference inside uninstrumented
# OpenCV dnn and would only add time), camera, core, geometry, bev_stitch and
# cli (single-threaded code).
TSAN_TESTS=(bev bev_ipm synth pipeline_synth calib pipeline_calibrate robotcar dataset pairs pairs_units reliability)

# Sanitizer reports go to files, so that a report in a `bipm` child process is
# caught even where the test expects that process to fail.
SAN_FLAGS="-O1 -gline-tables-only -DNDEBUG"
# Unity builds for the test trees (see the top of this file).
UNITY=(-DCMAKE_UNITY_BUILD=ON -DCMAKE_UNITY_BUILD_BATCH_SIZE=16)
export ASAN_SYMBOLIZER_PATH="${ASAN_SYMBOLIZER_PATH:-$(command -v llvm-symbolizer || true)}"

# timed LABEL COMMAND...: runs COMMAND and records its time for the table.
TIMES=$(mktemp)
trap 'rm -f "$TIMES" "$TIMES".*' EXIT
# Also records the CPU seconds (user + sys) of the children, which unlike the
# wall time does not depend on what else the machine is doing.
children_cpu() {  # CPU seconds of this shell's finished children, from `times`
  times >"$TIMES.cpu"  # not in a pipe: a subshell would report its own (zero) times
  tail -n 1 "$TIMES.cpu" | awk '{
    t = 0
    for (i = 1; i <= 2; ++i) { split($i, p, "m"); t += p[1] * 60 + p[2] }
    printf "%d", t }'
}
timed() {
  local label=$1 start cpu rc=0
  shift
  start=$(date +%s)
  children_cpu >"$TIMES.start"
  "$@" || rc=$?
  children_cpu >"$TIMES.end"
  echo "$label $(($(date +%s) - start)) $rc $(($(<"$TIMES.end") - $(<"$TIMES.start")))" >>"$TIMES"
  return $rc
}

stage_deps() {
  bash scripts/install_deps.sh
}

stage_release() {
  # Line tables (-g1) are enough for backtraces and cost a third less than -g.
  cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo "${UNITY[@]}" \
    -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O2 -g1 -DNDEBUG"
  timed "release:build" cmake --build "$BUILD_DIR" -j "$JOBS"
  timed "release:ctest" ctest --test-dir "$BUILD_DIR" --output-on-failure -j "$JOBS" "$@"
}

# Runs ctest in a sanitizer build with reports logged under $1/sanitizer-logs;
# fails when ctest fails or any report was written.
run_sanitized_ctest() {
  local dir=$1
  shift
  local logs=$ROOT/$dir/sanitizer-logs
  rm -rf "$logs"
  mkdir -p "$logs"
  local rc=0
  local env=()
  if [[ $dir == "$TSAN_DIR" ]]; then
    env=(TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1:log_path=$logs/tsan:suppressions=$ROOT/scripts/sanitizers/tsan.supp")
  else
    env=(ASAN_OPTIONS="halt_on_error=1:detect_leaks=1:log_path=$logs/asan"
      LSAN_OPTIONS="suppressions=$ROOT/scripts/sanitizers/lsan.supp:print_suppressions=0"
      UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1:log_path=$logs/ubsan")
  fi
  env "${env[@]}" ctest --test-dir "$dir" --output-on-failure -j "$JOBS" "$@" || rc=$?
  if compgen -G "$logs/*" >/dev/null; then
    echo "test.sh: sanitizer reports in $logs:" >&2
    for f in "$logs"/*; do
      echo "--- $f" >&2
      head -n 60 "$f" >&2
    done
    rc=1
  fi
  return $rc
}

stage_asan() {
  cmake -S . -B "$ASAN_DIR" -G Ninja -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="$SAN_FLAGS" -DBIPM_SANITIZE=ON "${UNITY[@]}"
  timed "asan:build" cmake --build "$ASAN_DIR" -j "$JOBS"
  timed "asan:ctest" run_sanitized_ctest "$ASAN_DIR" -E "$ASAN_SKIP"
}

stage_tsan() {
  cmake -S . -B "$TSAN_DIR" -G Ninja -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="$SAN_FLAGS" -DBIPM_TSAN=ON "${UNITY[@]}"
  timed "tsan:build" cmake --build "$TSAN_DIR" -j "$JOBS" --target bipm \
    $(printf 'test_%s ' "${TSAN_TESTS[@]}")
  local regex
  # infer_torch_fixtures: the model and dataset of reliability's EvalFaults.
  regex="^($(IFS='|'; echo "${TSAN_TESTS[*]}")|infer_torch_fixtures)$"
  timed "tsan:ctest" run_sanitized_ctest "$TSAN_DIR" -R "$regex"
}

stage_fuzz() {
  cmake -S . -B "$FUZZ_DIR" -G Ninja -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="$SAN_FLAGS" -DBIPM_FUZZ=ON -DBIPM_BUILD_TESTS=OFF -DBIPM_PCH=OFF
  timed "fuzz:build" cmake --build "$FUZZ_DIR" -j "$JOBS" --target bipm_fuzz_all
  local exe=""
  [[ -x $BUILD_DIR/apps/bipm ]] && exe=$ROOT/$BUILD_DIR/apps/bipm
  BIPM_FUZZ_BUILD="$ROOT/$FUZZ_DIR" BIPM_FUZZ_PARALLEL=2 BIPM_JOBS="$JOBS" BIPM_EXE="$exe" \
    timed "fuzz:run" bash scripts/fuzz.sh "$FUZZ_SECONDS"
}

declare -a SUMMARY=()
failed=0
total_start=$(date +%s)
for stage in deps release asan tsan fuzz; do
  if [[ $STAGES != *",$stage,"* ]]; then
    SUMMARY+=("$(printf '%-14s %9s  %s' "$stage" "-" skipped)")
    continue
  fi
  echo "=== test.sh: stage $stage ($(date -u +%H:%M:%S) UTC)"
  start=$(date +%s)
  set +e
  if [[ $stage == release ]]; then
    (set -e; stage_release "$@")
  else
    (set -e; "stage_$stage")
  fi
  rc=$?
  set -e
  seconds=$(($(date +%s) - start))
  result=ok
  if [[ $rc -ne 0 ]]; then
    result="FAILED (exit $rc)"
    failed=1
  fi
  SUMMARY+=("$(printf '%-14s %6d:%02d  %s' "$stage" $((seconds / 60)) $((seconds % 60)) "$result")")
  while read -r label part part_rc part_cpu; do
    [[ $label == "$stage":* ]] || continue
    SUMMARY+=("$(printf '  %-12s %6d:%02d  %-8s %6d CPU-s' "${label#*:}" $((part / 60)) \
      $((part % 60)) "$([[ $part_rc -eq 0 ]] && echo ok || echo "FAILED")" "$part_cpu")")
  done <"$TIMES"
  # Without the packages no build can work.
  if [[ $stage == deps && $rc -ne 0 ]]; then break; fi
done
total=$(($(date +%s) - total_start))
echo
echo "=== test.sh: stage times (min:s, $(nproc) cores)"
printf '%s\n' "${SUMMARY[@]}"
printf '%-14s %6d:%02d  %s\n' total $((total / 60)) $((total % 60)) \
  "$([[ $failed -eq 0 ]] && echo ok || echo FAILED)"
exit $failed
