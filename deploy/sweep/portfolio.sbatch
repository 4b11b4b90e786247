#!/usr/bin/env bash
# The portfolio sweep (rally exp portfolio, its defaults: PG over γ ∈ {0.1, 1, 5, 10},
# 10 seeds each) as a Slurm array job of four shards, from the repository's root (Slurm
# opens the log folder before the script runs, so it must exist):
#   mkdir -p sweep-out && sbatch deploy/sweep/portfolio.sbatch
# then, when all four are done, the whole sweep's table and figures:
#   rally exp merge --from "$(ls sweep-out/shard-*-of-4.jsonl | paste -sd,)" portfolio --out sweep-out
#SBATCH --job-name=rally-portfolio
#SBATCH --array=1-4
#SBATCH --cpus-per-task=8
#SBATCH --time=01:00:00
#SBATCH --output=sweep-out/slurm-%A-%a.log
set -euo pipefail
# rally's runs are parallel over rayon's pool: as many threads as Slurm gave cores.
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}
export SWEEP_DIR=${SWEEP_DIR:-sweep-out}
# Slurm runs a copy of this script from its spool: the repository is where sbatch ran.
exec "${SLURM_SUBMIT_DIR:-.}/deploy/sweep/run-shard.sh" portfolio "$@"
