#!/usr/bin/env bash
# Submits a sweep to Slurm as a job array of N shards and a merge job that runs when every
# shard has succeeded; prints the two job ids.
#
#   scripts/slurm-submit.sh EXPERIMENT.toml OUT.jsonl N [more `ibps sweep` flags]
#
# The shards go to OUT.shards/ (or SHARD_DIR). Extra sbatch options (partition, account, time
# limit) can be given in SBATCH_* environment variables, which sbatch reads itself.
set -euo pipefail
if [ $# -lt 3 ]; then
    echo "usage: $0 EXPERIMENT.toml OUT.jsonl N [ibps sweep flags]" >&2
    exit 2
fi
exp=$1 out=$2 n=$3
shift 3
here=$(cd "$(dirname "$0")" && pwd)
dir=${SHARD_DIR:-$out.shards}
ibps=${IBPS:-ibps}
array=$(sbatch --parsable --array="1-$n" "$here/slurm-sweep.sbatch" "$exp" "$dir" "$@")
shards=""
for i in $(seq 1 "$n"); do shards="$shards $dir/shard-$i.jsonl"; done
merge=$(sbatch --parsable --job-name=ibps-merge --dependency="afterok:$array" \
    --wrap "$ibps merge$shards --out $out")
echo "shards: job $array; merge: job $merge"
