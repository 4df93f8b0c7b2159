#!/bin/bash
# A 10 000-run study of experiment 1 on a Slurm cluster: 100 array tasks of
# 100 runs each (5 000 perturbation sets x 2 noise seeds), then one merge.
# Submit from the repository's root, with the release binary built once on
# a shared file system (cargo build --release -p srx-app):
#
#   sbatch docs/cluster/sweep-array.slurm
#   # after the array: the table, sweep.csv and the heatmap of all 10 000 runs
#   sbatch --dependency=afterok:<array job id> --wrap \
#     'target/release/srx-controller sweep merge --out out/study out/study/shards'
#
# Each task finds its shard in SLURM_ARRAY_TASK_ID (less SLURM_ARRAY_TASK_MIN)
# of SLURM_ARRAY_TASK_COUNT and runs the runs r with r mod 100 = its index of
# the whole study's plan; a task that fails can be run again alone
# (sbatch --array=37 ...): its rows are the same. Not run here (see
# docs/results.md, "Sweeps on a cluster").
#SBATCH --job-name=srx-sweep
#SBATCH --array=0-99
#SBATCH --cpus-per-task=4
#SBATCH --mem=1G
#SBATCH --time=00:30:00
#SBATCH --output=out/study/logs/%A_%a.log
set -euo pipefail
mkdir -p out/study/shards out/study/logs
exec target/release/srx-controller sweep \
  --experiment experiments/visual-tracking.toml \
  --runs 5000 --seeds 2 --seed 1 \
  --jobs "${SLURM_CPUS_PER_TASK:-1}" \
  --out out/study/shards
