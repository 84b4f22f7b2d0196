#!/usr/bin/env bash
# Joins a sweep's shards once the array has finished (see deploy/slurm/sweep.sbatch):
#
#   mergeid=$(sbatch --parsable --dependency=afterok:$jobid deploy/slurm/merge.sbatch out/paper_1000)
#SBATCH --job-name=reasonable-sweep-merge
#SBATCH --cpus-per-task=1
#SBATCH --mem=512M
#SBATCH --time=00:10:00
set -euo pipefail
exec bash "${SLURM_SUBMIT_DIR:-.}/deploy/sweep-merge.sh" "$@"
