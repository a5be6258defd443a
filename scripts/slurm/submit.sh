#!/usr/bin/env bash
# Submits a sharded bipm run to Slurm: a job array of N shard tasks and a
# merge job that starts when all of them succeeded. See docs/cluster.md.
#
#   scripts/slurm/submit.sh --shards 64 --cpus 8 --mem 16G --time 4:00:00 -- \
#       pairs --list night.csv --root /shared/robotcar --calib calib.yaml --out /shared/pairs_night
#
# Resubmit only some shards of the same run (what `bipm merge` asked for):
#   scripts/slurm/submit.sh --shards 64 --array 3,17-19 ... -- pairs ... (same arguments)
#
# Prints "array_job=<id> merge_job=<id>". Options:
#   --shards N        number of shards (required); task K runs --shard K/N
#   --array LIST      tasks to submit (default 0-(N-1)), e.g. to resubmit 3,17-19
#   --cpus C          --cpus-per-task, passed to bipm as --threads (default 4)
#   --mem M           --mem of each task (e.g. 16G; default: the cluster's)
#   --time T          --time of each task (a task requeues itself 120 s before it)
#   --partition P     partition of the tasks and the merge job
#   --max-running R   at most R tasks at once (--array=...%R)
#   --log-dir DIR     job logs (default: <out>.slurm-logs beside the output)
#   --sbatch-arg ARG  any further sbatch option for both jobs (repeatable)
#   --no-merge        no merge job (run `bipm merge <out>` yourself)
# Environment: BIPM = the bipm executable (default: bipm on PATH, else this
# checkout's build/apps/bipm); it must be visible from every compute node.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
usage() { sed -n '2,27p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; exit 2; }

shards="" array="" cpus=4 mem="" time_limit="" partition="" max_running="" log_dir=""
merge=1
extra=()
while [ $# -gt 0 ]; do
  case "$1" in
    --shards) shards="$2"; shift 2 ;;
    --array) array="$2"; shift 2 ;;
    --cpus) cpus="$2"; shift 2 ;;
    --mem) mem="$2"; shift 2 ;;
    --time) time_limit="$2"; shift 2 ;;
    --partition) partition="$2"; shift 2 ;;
    --max-running) max_running="$2"; shift 2 ;;
    --log-dir) log_dir="$2"; shift 2 ;;
    --sbatch-arg) extra+=("$2"); shift 2 ;;
    --no-merge) merge=0; shift ;;
    --) shift; break ;;
    -h|--help) usage ;;
    *) echo "submit.sh: unknown option '$1' (the bipm command goes after --)" >&2; exit 2 ;;
  esac
done
[ $# -gt 0 ] || { echo "submit.sh: no bipm command after --" >&2; exit 2; }
[[ "$shards" =~ ^[1-9][0-9]*$ ]] || { echo "submit.sh: --shards N (N >= 1) is required" >&2; exit 2; }
[[ "$cpus" =~ ^[1-9][0-9]*$ ]] || { echo "submit.sh: --cpus must be a positive integer" >&2; exit 2; }
command="$1"
case "$command" in
  pairs|ipm|eval) ;;
  *) echo "submit.sh: the command must be pairs, ipm or eval, got '$command'" >&2; exit 2 ;;
esac
for arg in "$@"; do
  case "$arg" in
    --shard|--shard=*|--threads|--threads=*)
      echo "submit.sh: do not pass $arg; it comes from the array task and --cpus" >&2; exit 2 ;;
  esac
done
# The output directory, for the merge job and the default log folder.
out=""
args=("$@")
for ((i = 0; i < ${#args[@]}; ++i)); do
  case "${args[i]}" in
    --out) out="${args[i+1]:-}" ;;
    --out=*) out="${args[i]#--out=}" ;;
  esac
done
[ -n "$out" ] || { echo "submit.sh: the bipm command needs --out DIR" >&2; exit 2; }
out="$(realpath -m "$out")"

if [ -z "${BIPM:-}" ]; then
  if command -v bipm >/dev/null 2>&1; then BIPM="$(command -v bipm)";
  elif [ -x "$here/../../build/apps/bipm" ]; then BIPM="$here/../../build/apps/bipm";
  else echo "submit.sh: set BIPM to the bipm executable" >&2; exit 2; fi
fi
BIPM="$(realpath "$BIPM")"
[ -n "$log_dir" ] || log_dir="${out%/}.slurm-logs"
mkdir -p "$log_dir"

common=(--parsable --export="ALL,BIPM=$BIPM,BIPM_SHARDS=$shards")
[ -n "$partition" ] && common+=(--partition="$partition")
common+=("${extra[@]}")
[ -n "$array" ] || array="0-$((shards - 1))"
[ -n "$max_running" ] && array="${array}%${max_running}"
task=(--array="$array" --cpus-per-task="$cpus" --job-name="bipm-$command"
      --output="$log_dir/%x-%A_%a.out" --signal=B:USR1@120)
[ -n "$mem" ] && task+=(--mem="$mem")
[ -n "$time_limit" ] && task+=(--time="$time_limit")

array_job="$(sbatch "${common[@]}" "${task[@]}" "$here/shard.sbatch" "$@")"
array_job="${array_job%%;*}"
merge_job=""
if [ "$merge" = 1 ]; then
  merge_job="$(sbatch "${common[@]}" --dependency="afterok:$array_job" --kill-on-invalid-dep=yes \
    --job-name="bipm-merge" --cpus-per-task="$cpus" --output="$log_dir/%x-%j.out" \
    "$here/merge.sbatch" "$out" --shards "$shards")"
  merge_job="${merge_job%%;*}"
fi
echo "array_job=$array_job merge_job=$merge_job"
echo "logs: $log_dir; watch with: squeue -j $array_job${merge_job:+,$merge_job}" >&2
