#!/usr/bin/env bash
# One shard of a sweep as one task of a Slurm job array; `scripts/slurm-submit.sh` submits the
# array and the merge that waits for it.
#
#   sbatch --array=1-N scripts/slurm-sweep.sbatch EXPERIMENT.toml DIR [more `ibps sweep` flags]
#
# Task I of the N tasks runs shard I/N (the array may start at any index) on
# SLURM_CPUS_PER_TASK threads and writes DIR/shard-I.jsonl. A task that is requeued resumes its
# shard's file. IBPS names the ibps binary (default: `ibps` on the PATH).
#SBATCH --job-name=ibps-sweep
#SBATCH --cpus-per-task=1
#SBATCH --time=04:00:00
#SBATCH --output=ibps-sweep-%A_%a.out
set -euo pipefail
if [ $# -lt 2 ]; then
    echo "usage: sbatch --array=1-N $0 EXPERIMENT.toml DIR [ibps sweep flags]" >&2
    exit 2
fi
exp=$1 dir=$2
shift 2
: "${SLURM_ARRAY_TASK_ID:?run this as a job array: sbatch --array=1-N $0 ...}"
n=${SLURM_ARRAY_TASK_COUNT:?}
i=$((SLURM_ARRAY_TASK_ID - ${SLURM_ARRAY_TASK_MIN:-1} + 1))
mkdir -p "$dir"
exec "${IBPS:-ibps}" sweep "$exp" --shard "$i/$n" --threads "${SLURM_CPUS_PER_TASK:-1}" \
    --out "$dir/shard-$i.jsonl" "$@"
