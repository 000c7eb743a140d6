#!/bin/bash
#SBATCH --job-name=smode-lqr-table3
#SBATCH --array=0-279%2
#SBATCH --output=/work/exp/t3/ablation-table3/slurm/logs/%A_%a.out
#SBATCH --chdir=/work/exp
#SBATCH --signal=B:TERM@120
#SBATCH --cpus-per-task=1
# One cell of the grid per array task (smode ablate --cell): docs/cluster.md.
exec /work/main/target/debug/smode --out /work/exp/t3 ablate --what table3 --steps 20000 --cell "$SLURM_ARRAY_TASK_ID"
