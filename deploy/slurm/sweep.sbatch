#!/bin/bash
# A sweep as a Slurm job array: one array task per shard. `agv sweep --shards` reads the index
# from SLURM_ARRAY_TASK_ID (counted from SLURM_ARRAY_TASK_MIN) and N from SLURM_ARRAY_TASK_COUNT.
# OUT must be on a file system every node sees. Merge when the array is done:
#
#   sbatch deploy/slurm/sweep.sbatch
#   agv sweep-report "$OUT" --html "$OUT/report.html"
#
#SBATCH --job-name=agv-sweep
#SBATCH --array=0-15
#SBATCH --cpus-per-task=2
#SBATCH --mem=8G
#SBATCH --time=04:00:00
set -euo pipefail
OUT=${OUT:-$HOME/agv-sweeps/every_world}
agv sweep deploy/sweeps/every_world.toml --out "$OUT" --shards --jobs "${SLURM_CPUS_PER_TASK:-2}"
