#!/usr/bin/env python3
"""A paired contrast of settings: sum_k c_k x_k(r) per run r, mean with a 95% bootstrap interval.

x_k(r) is run r's mean fraction of optimal over t = 1..T (`true_utility / optimal_true_utility`
averaged over the interactions, as `ibps table` computes it) in setting k; with `--window LO:HI`
first, over t = LO..HI only. The runs of every
setting share their seeds, so run r of each setting is paired with run r of the others (only runs
complete in every setting named are used). The interval is a 95% percentile bootstrap over runs
(10,000 resamples, fixed seed). Python standard library only.

    # is the effect of M_E (1 -> 1/4 at M_A = 1) larger than that of M_A (1 -> 1/4 at M_E = 1/4)?
    python3 scripts/contrast.py results/gridworld-sensitivity.jsonl \\
      +1 "ME=1/4 MA=1" -1 "ME=1 MA=1" -1 "ME=1/4 MA=1/4" +1 "ME=1/4 MA=1"
    # learnt competence against the oracle over the first 20 interactions
    python3 scripts/contrast.py --window 1:20 results/competence.jsonl +1 "ME=1/4 MA=learn" -1 "ME=1/4 MA=1/4"
"""

import json
import random
import sys
from collections import defaultdict


def main(argv):
    lo, hi = 1, None
    if argv[:1] == ["--window"] and len(argv) > 1:
        lo, hi = (int(x) for x in argv[1].split(":"))
        argv = argv[2:]
    if len(argv) < 3 or len(argv) % 2 != 1:
        raise SystemExit(__doc__)
    path, terms = argv[0], [(float(argv[i]), argv[i + 1]) for i in range(1, len(argv), 2)]
    header, frac, count = None, defaultdict(float), defaultdict(int)
    with open(path) as f:
        for line in f:
            try:
                d = json.loads(line)
            except json.JSONDecodeError:
                continue  # a half-written last line
            if "header" in d:
                header = d["header"]
            elif "setting" in d and d.get("optimal_true_utility"):
                if d["interaction"] < lo or (hi is not None and d["interaction"] > hi):
                    count[(d["setting"], d["run"], "all")] += 1
                    continue
                key = (d["setting"], d["run"])
                frac[key] += d["true_utility"] / d["optimal_true_utility"]
                count[key] += 1
    if header is None:
        raise SystemExit(f"{path}: no header")
    t = header["interactions"]
    hi = t if hi is None else hi
    if not 1 <= lo <= hi <= t:
        raise SystemExit(f"--window must lie within 1:{t}")
    width = hi - lo + 1
    labels = {s["label"] for s in header["settings"]}
    for _, lab in terms:
        if lab not in labels:
            raise SystemExit(f"{path}: no setting `{lab}`")
    runs = [r for r in range(header["runs"]) if all(count[(lab, r)] + count[(lab, r, "all")] == t for _, lab in terms)]
    if not runs:
        raise SystemExit("no run is complete in every setting named")
    x = [sum(c * frac[(lab, r)] / width for c, lab in terms) for r in runs]
    n = len(x)
    rng = random.Random(0)
    boot = sorted(sum(x[rng.randrange(n)] for _ in range(n)) / n for _ in range(10_000))
    desc = " ".join(f"{c:+g} [{lab}]" for c, lab in terms)
    print(f"t = {lo}..{hi}: {desc}: {sum(x) / n:+.3f} [{boot[249]:+.3f}, {boot[9749]:+.3f}] over {n} paired runs")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
