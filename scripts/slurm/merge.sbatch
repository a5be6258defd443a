#!/usr/bin/env bash
# `bipm merge DATASET` once every shard task succeeded (submit.sh submits it
# with --dependency=afterok:<array job>). Exit 3 = incomplete: the log names
# the shards to resubmit (scripts/slurm/submit.sh --resubmit K,...).
set -uo pipefail
BIPM="${BIPM:-bipm}"
: "${1:?usage: merge.sbatch DATASET [--shards N]}"
echo "merge on $(hostname -s): $BIPM merge $*"
exec "$BIPM" --threads "${SLURM_CPUS_PER_TASK:-1}" merge "$@"
