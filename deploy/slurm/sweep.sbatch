#!/usr/bin/env bash
# A sweep as a Slurm job array: one shard per array task. Submit from the repository's root
# (the directory holding deploy/ and the sweep file), N tasks for N shards:
#
#   jobid=$(sbatch --parsable --array=0-15 deploy/slurm/sweep.sbatch sweeps/paper_1000.toml out/paper_1000)
#   mergeid=$(sbatch --parsable --dependency=afterok:$jobid deploy/slurm/merge.sbatch out/paper_1000)
#
# The array must be contiguous and start anywhere (0-15 or 1-16): K/N comes from the task's
# place in it. A requeued or re-submitted task resumes its shard. The rows end up in
# out/paper_1000/merged/runs.{csv,parquet} (docs/sweeps.md). A task cancelled and put back
# (task 3 here) breaks the merge's afterok on the whole array; point it at the tasks:
#
#   scancel ${jobid}_3
#   scontrol requeue ${jobid}_3
#   scontrol update jobid=${jobid}_3 starttime=now
#   scontrol update jobid=$mergeid dependency=afterok:$(seq -s : -f "${jobid}_%.0f" 0 15)
#SBATCH --job-name=reasonable-sweep
#SBATCH --cpus-per-task=2
#SBATCH --mem=512M
#SBATCH --time=01:00:00
#SBATCH --requeue
set -euo pipefail
# Slurm runs a copy of this script from its spool: the scripts are found from the submit directory.
exec bash "${SLURM_SUBMIT_DIR:-.}/deploy/sweep-shard.sh" "$@"
