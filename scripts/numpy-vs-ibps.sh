#!/usr/bin/env bash
# Times scripts/numpy_reference.py against ibps on one core, alternating ROUNDS times (default 2):
# (a) the numpy implementation, 2 paper-scale sessions; (b) ibps, paper preset, resample-move
# with its default ellipses (mixed); (b') the same with the paper preset's fitted ellipses;
# (c) ibps, paper preset, the paper's chain; (d) ibps with its defaults.
# Usage: scripts/numpy-vs-ibps.sh [ROUNDS] [PYTHON] [CORE]; prints "label user sys wall" lines.
set -euo pipefail
rounds=${1:-2}
python=${2:-python3}
core=${3:-1}
ibps=${IBPS:-target/release/ibps}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1
t() { local label=$1; shift; /usr/bin/time -f "$label %U %S %e" -o "$out/t" taskset -c "$core" "$@" >"$out/$label.log" 2>&1; cat "$out/t"; }
for r in $(seq "$rounds"); do
    rm -f "$out"/*.jsonl # ibps run resumes from an existing file: start each round afresh
    echo "# round $r, $(date -u +%H:%M:%S) UTC, load $(cut -d' ' -f1-3 /proc/loadavg)"
    t numpy "$python" scripts/numpy_reference.py --sessions 2 --seed 1
    grep -h session "$out/numpy.log"
    t ibps-resample-move "$ibps" run --runs 2 --seed 1 --preset paper --rejuvenation resample-move --ellipses mixed --out "$out/a.jsonl" --quiet
    t ibps-resample-move-fitted "$ibps" run --runs 2 --seed 1 --preset paper --rejuvenation resample-move --out "$out/b.jsonl" --quiet
    t ibps-paper "$ibps" run --runs 2 --seed 1 --preset paper --rejuvenation paper --out "$out/c.jsonl" --quiet
    t ibps-defaults "$ibps" run --runs 2 --seed 1 --out "$out/d.jsonl" --quiet
    grep -h "run [0-9]" "$out"/ibps-*.log || true
done
