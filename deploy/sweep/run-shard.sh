#!/usr/bin/env bash
# One shard of a `rally exp` sweep, as a Slurm array task or a pod of a Kubernetes
# Indexed Job: runs `rally exp EXPERIMENT OPTIONS... --shard I/N --json` and writes its
# JSON lines to $SWEEP_DIR/shard-I-of-N.jsonl (whole, or not at all). The shard is the
# scheduler's:
#   Slurm (sbatch --array=1-N):  SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_MIN, SLURM_ARRAY_TASK_COUNT
#   Kubernetes (completionMode: Indexed): JOB_COMPLETION_INDEX (from 0) and SHARDS, the
#   Job's completions
# $RALLY is the rally binary (default: rally on the PATH). docs/sweeps.md has the rest.
#
#   usage: run-shard.sh EXPERIMENT [OPTIONS...]   e.g. run-shard.sh portfolio --algo npg
set -euo pipefail

if [[ $# -lt 1 ]]; then
    echo "usage: run-shard.sh EXPERIMENT [OPTIONS...]" >&2
    exit 2
fi
if [[ -n "${SLURM_ARRAY_TASK_ID:-}" ]]; then
    index=$((SLURM_ARRAY_TASK_ID - ${SLURM_ARRAY_TASK_MIN:-1} + 1))
    count=${SLURM_ARRAY_TASK_COUNT:?Slurm did not say how many tasks the array has}
elif [[ -n "${JOB_COMPLETION_INDEX:-}" ]]; then
    index=$((JOB_COMPLETION_INDEX + 1))
    count=${SHARDS:?set SHARDS to the completions of the Indexed Job}
else
    echo "run-shard.sh: no shard index: run it as a Slurm array task or in a Kubernetes Indexed Job" >&2
    exit 2
fi
dir=${SWEEP_DIR:?set SWEEP_DIR to a folder every shard can write to}
mkdir -p "$dir"
out="$dir/shard-$index-of-$count.jsonl"
"${RALLY:-rally}" exp "$@" --json --quiet --shard "$index/$count" > "$out.part"
mv "$out.part" "$out"
