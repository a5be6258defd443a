#!/usr/bin/env bash
# A real single-node Slurm cluster on this machine (munged, slurmctld, slurmd
# on localhost, private config and state in a temporary directory): submits
# scripts/slurm/submit.sh's job array of `bipm pairs --shard K/N` over a
# synthetic traversal plus its dependent merge job, waits for them, and
# compares the merged dataset with a single-process run byte for byte.
# Also resubmits one shard with --array to check the resubmission path.
#
# Usage: slurm_cluster_test.sh SOURCE_DIR BIPM_EXE
# Exit 77 (ctest SKIP_RETURN_CODE) without root or without slurm-wlm/munge.
set -uo pipefail
SOURCE_DIR="$(realpath "${1:?usage: slurm_cluster_test.sh SOURCE_DIR BIPM_EXE}")"
BIPM="$(realpath "${2:?usage: slurm_cluster_test.sh SOURCE_DIR BIPM_EXE}")"
export BIPM
WAIT_SECONDS="${BIPM_SLURM_TEST_TIMEOUT:-90}"

skip() { echo "SKIP: $*"; exit 77; }
[ "$(id -u)" -eq 0 ] || skip "the Slurm test starts munged/slurmctld/slurmd and needs root"
for tool in munged slurmctld slurmd sbatch scontrol squeue scancel sinfo; do
  command -v "$tool" >/dev/null 2>&1 ||
    skip "'$tool' not found: install the Debian packages slurm-wlm and munge (scripts/install_deps.sh)"
done

T="$(mktemp -d /tmp/bipm_slurm.XXXXXX)"
chmod 755 "$T"
pids=()
failed=1
cleanup() {
  [ -n "${SLURM_CONF:-}" ] && scancel --quiet --user=root >/dev/null 2>&1
  # Daemons in reverse start order, by the pids this script started.
  for ((i = ${#pids[@]} - 1; i >= 0; --i)); do kill -TERM "${pids[i]}" 2>/dev/null; done
  for ((i = 0; i < 50; ++i)); do
    alive=0
    for pid in "${pids[@]}"; do kill -0 "$pid" 2>/dev/null && alive=1; done
    [ "$alive" = 0 ] && break
    sleep 0.1
  done
  for pid in "${pids[@]}"; do kill -KILL "$pid" 2>/dev/null; done
  if [ "$failed" != 0 ]; then
    for log in "$T"/log/*.log "$T"/shared/*.slurm-logs/*.out; do
      [ -f "$log" ] && { echo "----- $log (last 40 lines)"; tail -n 40 "$log"; }
    done
  fi
  rm -rf "$T"
}
trap cleanup EXIT
trap 'exit 1' INT TERM
fail() { echo "FAIL: $*"; exit 1; }
elapsed() { echo "$(( $(date +%s) - START ))s"; }
START="$(date +%s)"

mkdir -p "$T"/{munge,log,state,spool,shared,data}
chmod 700 "$T/munge"
host="$(hostname -s)"
cpus="$(nproc)"
# Free ports, so a system Slurm or a second copy of this test does not clash.
read -r ctld_port slurmd_port < <(python3 - <<'PY'
import socket
ss = [socket.socket() for _ in range(2)]
for s in ss: s.bind(("127.0.0.1", 0))
print(*[s.getsockname()[1] for s in ss])
PY
)

# MUNGE with a private key and socket.
dd if=/dev/urandom of="$T/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$T/munge/munge.key"
munged --foreground --force --key-file="$T/munge/munge.key" --socket="$T/munge/munge.sock" \
  --pid-file="$T/munge/munged.pid" --log-file="$T/log/munged.log" \
  --seed-file="$T/munge/munged.seed" >"$T/log/munged.out" 2>&1 &
pids+=($!)

export SLURM_CONF="$T/slurm.conf"
cat >"$SLURM_CONF" <<CONF
ClusterName=bipmtest
SlurmctldHost=${host}(127.0.0.1)
SlurmctldPort=${ctld_port}
SlurmdPort=${slurmd_port}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
# cred_expire is also how long a requeued job waits before it starts again.
AuthInfo=socket=$T/munge/munge.sock,cred_expire=10
StateSaveLocation=$T/state
SlurmdSpoolDir=$T/spool
SlurmctldPidFile=$T/slurmctld.pid
SlurmdPidFile=$T/slurmd.pid
SlurmctldLogFile=$T/log/slurmctld.log
SlurmdLogFile=$T/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
SwitchType=switch/none
MpiDefault=none
ReturnToService=2
MinJobAge=600
SlurmdTimeout=30
InactiveLimit=0
KillWait=5
MailProg=/bin/true
NodeName=${host} NodeAddr=127.0.0.1 CPUs=${cpus} State=UNKNOWN
PartitionName=test Nodes=${host} Default=YES MaxTime=INFINITE State=UP OverSubscribe=NO
CONF

for ((i = 0; i < 50; ++i)); do [ -S "$T/munge/munge.sock" ] && break; sleep 0.1; done
[ -S "$T/munge/munge.sock" ] || fail "munged did not start"
slurmctld -D -c -f "$SLURM_CONF" >"$T/log/slurmctld.out" 2>&1 &
pids+=($!)
slurmd -D -f "$SLURM_CONF" >"$T/log/slurmd.out" 2>&1 &
pids+=($!)
ready=0
for ((i = 0; i < 300; ++i)); do
  state="$(sinfo -h -n "$host" -o %T 2>/dev/null)"
  case "$state" in idle*|mixed*|allocated*) ready=1; break ;; esac
  sleep 0.1
done
[ "$ready" = 1 ] || fail "the node did not come up (sinfo state '$state')"
echo "cluster up: node $host, $cpus CPUs, ports $ctld_port/$slurmd_port ($(elapsed))"

# A short synthetic traversal; labels every second frame.
"$BIPM" synth --preset test --frames 16 --supersample 1 --out "$T/data/drive" >"$T/log/synth.log" 2>&1 ||
  fail "bipm synth failed: $(tail -n 5 "$T/log/synth.log")"
pairs_args=(pairs "$T/data/drive" --calib "$SOURCE_DIR/calib/synth/test.yaml" --stride 2
            --min-coverage 0.05 --splits train=0.5,test=0.5 --tile-size 5)

wait_job() {  # wait_job ID: until it leaves the queue; prints its final state
  local id="$1" deadline=$(( $(date +%s) + WAIT_SECONDS )) state=""
  while [ "$(date +%s)" -lt "$deadline" ]; do
    state="$(scontrol show job "$id" -o 2>/dev/null | grep -o 'JobState=[A-Z_]*' | sort -u | tr '\n' ' ')"
    case "$state" in *PENDING*|*RUNNING*|*CONFIGURING*|*COMPLETING*|*REQUEUED*|"") sleep 0.5 ;;
      *) echo "$state"; return 0 ;;
    esac
  done
  echo "TIMEOUT $state"
}

# 1. The job array of 3 shards and the dependent merge job.
out="$T/shared/pairs"
ids="$("$SOURCE_DIR/scripts/slurm/submit.sh" --shards 3 --cpus 1 --time 5 -- "${pairs_args[@]}" --out "$out")" ||
  fail "submit.sh failed"
array_job="$(sed -n 's/.*array_job=\([0-9]*\).*/\1/p' <<<"$ids")"
merge_job="$(sed -n 's/.*merge_job=\([0-9]*\).*/\1/p' <<<"$ids")"
[ -n "$array_job" ] && [ -n "$merge_job" ] || fail "no job ids from submit.sh: '$ids'"
echo "submitted array job $array_job, merge job $merge_job ($(elapsed))"
state="$(wait_job "$merge_job")"
[ "$state" = "JobState=COMPLETED " ] || fail "merge job ended '$state'"
array_state="$(wait_job "$array_job")"
[ "$array_state" = "JobState=COMPLETED " ] || fail "array tasks ended '$array_state'"
logs="$out.slurm-logs"
for k in 0 1 2; do
  log="$logs/bipm-pairs-${array_job}_${k}.out"
  grep -q "shard $k/3 on $host, 1 threads" "$log" || fail "task $k did not run --shard $k/3 --threads 1 ($log)"
  grep -q "shard $k/3: exit 0" "$log" || fail "task $k failed ($log)"
done
grep -q "items complete; dataset-level files written" "$logs"/bipm-merge-"$merge_job".out ||
  fail "merge did not complete: $(cat "$logs"/bipm-merge-"$merge_job".out)"
echo "array and merge completed ($(elapsed))"

# 2. The single-process run gives the same bytes.
"$BIPM" --threads 2 "${pairs_args[@]}" --no-progress --out "$T/single" >"$T/log/single.log" 2>&1 ||
  fail "single run failed: $(tail -n 5 "$T/log/single.log")"
diff -r "$T/single" "$out" >"$T/log/diff.log" 2>&1 || fail "merged shards differ from the single run: $(head -n 20 "$T/log/diff.log")"
[ -s "$out/manifest.csv" ] && [ "$(wc -l <"$out/manifest.csv")" -gt 2 ] || fail "empty manifest"
echo "merged dataset byte-identical to the single run ($(wc -l <"$out/manifest.csv") manifest lines) ($(elapsed))"

# 3. Shards lost: after a re-run of shard 1 alone (say, a calibration fix
# went only to it) and a lost item of shard 0, merge names shards 0 and 2;
# resubmitting exactly those completes the dataset.
victim="$(sed -n '2p' "$out/manifest.csv" | cut -d, -f1)"
"$BIPM" --threads 1 "${pairs_args[@]}" --out "$out" --shard 1/3 >/dev/null 2>&1 || fail "shard 1/3 re-run failed"
rm -f "$out/.items/$victim.json"
"$BIPM" merge "$out" >"$T/log/merge_check.log" 2>&1
status=$?
[ "$status" = 3 ] || fail "merge of an incomplete dataset exited $status, expected 3: $(cat "$T/log/merge_check.log")"
resubmit="$(sed -n 's/.*resubmit shards \([0-9,-]*\) of 3.*/\1/p' "$T/log/merge_check.log")"
[ "$resubmit" = "0,2" ] || fail "merge asked to resubmit '$resubmit', expected 0,2: $(cat "$T/log/merge_check.log")"
ids="$("$SOURCE_DIR/scripts/slurm/submit.sh" --shards 3 --array "$resubmit" --cpus 1 -- "${pairs_args[@]}" --out "$out")" ||
  fail "resubmission failed"
merge_job="$(sed -n 's/.*merge_job=\([0-9]*\).*/\1/p' <<<"$ids")"
state="$(wait_job "$merge_job")"
[ "$state" = "JobState=COMPLETED " ] || fail "merge job after the resubmission ended '$state'"
diff -r "$T/single" "$out" >"$T/log/diff.log" 2>&1 || fail "resubmitted dataset differs: $(head -n 20 "$T/log/diff.log")"
echo "resubmitted shards $resubmit of 3, merged again: byte-identical ($(elapsed))"

# 4. Requeue: the time-limit signal (USR1, sent here by hand) makes a running
# task stop bipm and requeue itself; the task runs again and resumes. The
# first attempt waits in a wrapper, so the signal always finds it running.
cat >"$T/bipm_slow_start" <<WRAP
#!/usr/bin/env bash
[ "\${SLURM_RESTART_COUNT:-0}" = 0 ] && sleep 4
exec "$BIPM" "\$@"
WRAP
chmod +x "$T/bipm_slow_start"
out="$T/shared/requeue"
ids="$(BIPM="$T/bipm_slow_start" "$SOURCE_DIR/scripts/slurm/submit.sh" --shards 2 --cpus 1 --time 5 \
  -- "${pairs_args[@]}" --out "$out")" || fail "submit.sh failed"
array_job="$(sed -n 's/.*array_job=\([0-9]*\).*/\1/p' <<<"$ids")"
merge_job="$(sed -n 's/.*merge_job=\([0-9]*\).*/\1/p' <<<"$ids")"
log="$out.slurm-logs/bipm-pairs-${array_job}_0.out"
for ((i = 0; i < 100; ++i)); do grep -q "shard 0/2 on" "$log" 2>/dev/null && break; sleep 0.1; done
scancel --batch --signal=USR1 "${array_job}_0" || fail "could not signal task 0"
state="$(wait_job "$merge_job")"
[ "$state" = "JobState=COMPLETED " ] || fail "merge job after the requeue ended '$state'"
grep -q "time limit near, stopping and requeueing" "$log" || fail "task 0 did not requeue itself: $(cat "$log")"
grep -q "restart 1" "$log" || fail "task 0 did not run again: $(cat "$log")"
diff -r "$T/single" "$out" >"$T/log/diff.log" 2>&1 || fail "requeued dataset differs: $(head -n 20 "$T/log/diff.log")"
echo "task 0 requeued itself on USR1, resumed; merged: byte-identical ($(elapsed))"

failed=0
echo "PASS: Slurm job array + merge == single run ($(elapsed))"
