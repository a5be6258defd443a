#!/usr/bin/env bash
# One shard of a `bipm pairs|ipm|eval` run, as one task of a Slurm job array.
# Submitted by scripts/slurm/submit.sh; arguments: the bipm command line
# without --shard and --threads, e.g.  pairs /data/T1 --calib c.yaml --out /shared/pairs
#
#   task K of `sbatch --array=0-(N-1)`  ->  bipm --threads $SLURM_CPUS_PER_TASK ... --shard K/N
#
# Resumable: a shard keeps every item it already committed, so a requeued
# (preempted, node failure, time limit) task only builds what is missing.
# Slurm sends SIGUSR1 to this script 120 s before the time limit (--signal in
# submit.sh); the script then stops bipm and requeues its own task, so long
# shards go on in a new allocation instead of failing. A preempting
# scheduler requeues by itself (--requeue).
#SBATCH --requeue
#SBATCH --open-mode=append
set -uo pipefail

: "${SLURM_ARRAY_TASK_ID:?shard.sbatch runs as a job array task (sbatch --array=0-(N-1))}"
: "${SLURM_ARRAY_TASK_COUNT:?shard.sbatch runs as a job array task}"
BIPM="${BIPM:-bipm}"
THREADS="${SLURM_CPUS_PER_TASK:-1}"
# SLURM_ARRAY_TASK_COUNT counts the tasks of THIS submission: a resubmission of
# some shards (--array=1,4) must keep the original N, which submit.sh passes.
SHARDS="${BIPM_SHARDS:-$SLURM_ARRAY_TASK_COUNT}"
SHARD="${SLURM_ARRAY_TASK_ID}/${SHARDS}"

child=""
requeue() {
  echo "shard ${SHARD}: time limit near, stopping and requeueing job ${SLURM_JOB_ID}"
  if [ -n "$child" ]; then
    kill -TERM "$child" 2>/dev/null
    wait "$child" 2>/dev/null
  fi
  scontrol requeue "${SLURM_JOB_ID}"
  exit 0
}
trap requeue USR1
# Preemption or scancel: pass the signal on, so bipm stops between atomic writes.
trap 'if [ -n "$child" ]; then kill -TERM "$child" 2>/dev/null; wait "$child"; fi; exit 143' TERM

echo "shard ${SHARD} on $(hostname -s), ${THREADS} threads, restart ${SLURM_RESTART_COUNT:-0}: $BIPM $*"
# In the background, so the traps run while bipm works.
"$BIPM" --threads "$THREADS" --log-level "${BIPM_LOG_LEVEL:-info}" "$@" \
  --shard "$SHARD" &
child=$!
wait "$child"
status=$?
child=""
echo "shard ${SHARD}: exit ${status}"
exit "$status"
