#!/usr/bin/env bash
# A sweep as a Slurm job array: one shard per array task. Submit from the repository's root
# (the directory holding deploy/ and the sweep file), N tasks for N shards:
#
#   jobid=$(sbatch --parsable --array=0-15 deploy/slurm/sweep.sbatch sweeps/paper_1000.toml out/paper_1000)
#   sbatch --dependency=afterok:$jobid deploy/slurm/merge.sbatch out/paper_1000
#
# The array must be contiguous and start anywhere (0-15 or 1-16): K/N comes from the task's
# place in it. A requeued or re-submitted task resumes its shard. The rows end up in
# out/paper_1000/merged/runs.{csv,parquet} (docs/sweeps.md).
#SBATCH --job-name=reasonable-sweep
#SBATCH --cpus-per-task=2
#SBATCH --mem=512M
#SBATCH --time=01:00:00
#SBATCH --requeue
set -euo pipefail
# Slurm runs a copy of this script from its spool: the scripts are found from the submit directory.
exec bash "${SLURM_SUBMIT_DIR:-.}/deploy/sweep-shard.sh" "$@"
