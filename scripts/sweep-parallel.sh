#!/usr/bin/env bash
# Runs a sweep as N shards side by side on one host, then merges them into one results file,
# the same file (with --no-timing, byte for byte) as `ibps sweep EXPERIMENT --out OUT`.
#
#   scripts/sweep-parallel.sh EXPERIMENT.toml OUT.jsonl N [more `ibps sweep` flags]
#
# Uses GNU parallel when it is installed, `xargs -P` otherwise. Each shard runs on THREADS
# threads (default 1) and writes DIR/shard-I.jsonl (DIR: OUT.shards unless SHARD_DIR is set); a
# shard that was interrupted resumes where it stopped when the script is run again. IBPS names
# the ibps binary (default: `ibps` on the PATH).
set -euo pipefail
if [ $# -lt 3 ]; then
    echo "usage: $0 EXPERIMENT.toml OUT.jsonl N [ibps sweep flags]" >&2
    exit 2
fi
exp=$1 out=$2 n=$3
shift 3
ibps=${IBPS:-ibps}
threads=${THREADS:-1}
dir=${SHARD_DIR:-$out.shards}
mkdir -p "$dir"
if command -v parallel >/dev/null 2>&1; then
    parallel --will-cite --halt now,fail=1 \
        "$ibps" sweep "$exp" --shard "{}/$n" --threads "$threads" --out "$dir/shard-{}.jsonl" "$@" \
        ::: $(seq 1 "$n")
else
    seq 1 "$n" | xargs -P "$n" -I{} \
        "$ibps" sweep "$exp" --shard "{}/$n" --threads "$threads" --out "$dir/shard-{}.jsonl" "$@"
fi
shards=()
for i in $(seq 1 "$n"); do shards+=("$dir/shard-$i.jsonl"); done
"$ibps" merge "${shards[@]}" --out "$out"
