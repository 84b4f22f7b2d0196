#!/usr/bin/env bash
# One shard of a sweep, as a cluster engine runs it: works out K/N from the engine's own task
# index, then runs `reasonable sweep SWEEP --shard K/N` into OUT_ROOT/shard-K-of-N. A shard that
# is run again (a retried task, a requeued job) resumes from the rows it had finished.
#
#   Slurm job array:         SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_MIN, SLURM_ARRAY_TASK_COUNT
#                            (a contiguous --array=0-(N-1); cores from SLURM_CPUS_PER_TASK)
#   Kubernetes Indexed Job:  JOB_COMPLETION_INDEX (0-based), SHARDS = the Job's completions
#                            (cores from JOBS, else every core the container sees)
#
# usage: deploy/sweep-shard.sh SWEEP.toml OUT_ROOT      (REASONABLE_BIN: the binary to use)
set -euo pipefail
sweep=${1:?usage: deploy/sweep-shard.sh SWEEP.toml OUT_ROOT}
out_root=${2:?usage: deploy/sweep-shard.sh SWEEP.toml OUT_ROOT}
bin=${REASONABLE_BIN:-reasonable}

if [ -n "${SLURM_ARRAY_TASK_ID:-}" ]; then
  k=$(( SLURM_ARRAY_TASK_ID - ${SLURM_ARRAY_TASK_MIN:-0} + 1 ))
  n=${SLURM_ARRAY_TASK_COUNT:?SLURM_ARRAY_TASK_COUNT is not set: submit as a job array}
  jobs=${SLURM_CPUS_PER_TASK:-1}
elif [ -n "${JOB_COMPLETION_INDEX:-}" ]; then
  k=$(( JOB_COMPLETION_INDEX + 1 ))
  n=${SHARDS:?set SHARDS to the number of completions of the Job}
  jobs=${JOBS:-$(nproc)}
else
  echo "sweep-shard.sh: neither SLURM_ARRAY_TASK_ID (Slurm) nor JOB_COMPLETION_INDEX (Kubernetes) is set" >&2
  exit 2
fi
if [ "$k" -lt 1 ] || [ "$k" -gt "$n" ]; then
  echo "sweep-shard.sh: shard $k of $n is out of range (a job array must be contiguous, --array=0-$((n - 1)))" >&2
  exit 2
fi
mkdir -p "$out_root"
exec "$bin" sweep "$sweep" --shard "$k/$n" --out "$out_root/shard-$k-of-$n" --jobs "$jobs" --quiet
