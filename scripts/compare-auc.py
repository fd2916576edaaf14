#!/usr/bin/env python3
"""Compares two results files of the same study setting by setting: the mean fraction of the
optimum over t = 1..T (the area under a run's learning curve, as `ibps table` reports it), with
the difference B - A and three 95% intervals over runs: paired by run (run r of both files uses
the same seed) with the percentile bootstrap that `ibps table` uses for its intervals (10,000
resamples, fixed seed, as scripts/contrast.py), paired with Student's t, and unpaired with
Welch's t.

    python3 scripts/compare-auc.py results/gridworld-sensitivity.jsonl \
        results/gridworld-sensitivity-lanes.jsonl

A file whose name ends in .gz is read through gzip.
"""
import gzip
import json
import math
import random
import sys
from collections import defaultdict


def auc(path):
    curves = defaultdict(lambda: defaultdict(list))
    opener = gzip.open if path.endswith(".gz") else open
    with opener(path, "rt") as f:
        for line in f:
            row = json.loads(line)
            if "header" in row:
                continue
            frac = row["true_utility"] / row["optimal_true_utility"]
            curves[row["setting"]][row["run"]].append((row["interaction"], frac))
    out = {}
    for setting, runs in curves.items():
        out[setting] = {r: sum(f for _, f in sorted(c)) / len(c) for r, c in runs.items()}
    return out


def mean_sd(xs):
    m = sum(xs) / len(xs)
    return m, math.sqrt(sum((x - m) ** 2 for x in xs) / (len(xs) - 1))


# 97.5% quantiles of Student's t for 2..40 degrees of freedom (normal beyond)
T975 = {2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262,
        10: 2.228, 12: 2.179, 15: 2.131, 20: 2.086, 25: 2.060, 30: 2.042, 40: 2.021}


def t975(df):
    keys = [k for k in sorted(T975) if k <= df]
    return T975[keys[-1]] if keys else T975[2]


def bootstrap(xs):
    n = len(xs)
    rng = random.Random(0)
    boot = sorted(sum(xs[rng.randrange(n)] for _ in range(n)) / n for _ in range(10_000))
    return boot[249], boot[9749]


def main():
    a, b = auc(sys.argv[1]), auc(sys.argv[2])
    print(f"| setting | A: {sys.argv[1]} | B: {sys.argv[2]} | B - A paired, bootstrap "
          "| B - A paired, t | B - A Welch |")
    print("|---|---|---|---|---|---|")
    for setting in a:
        runs = sorted(set(a[setting]) & set(b.get(setting, {})))
        xa = [a[setting][r] for r in runs]
        xb = [b[setting][r] for r in runs]
        (ma, sa), (mb, sb) = mean_sd(xa), mean_sd(xb)
        n = len(runs)
        diffs = [y - x for x, y in zip(xa, xb)]
        md, sd = mean_sd(diffs)
        blo, bhi = bootstrap(diffs)
        hp = t975(n - 1) * sd / math.sqrt(n)
        se = math.sqrt(sa**2 / n + sb**2 / n)
        df = se**4 / ((sa**2 / n) ** 2 / (n - 1) + (sb**2 / n) ** 2 / (n - 1))
        hw = t975(int(df)) * se
        print(f"| {setting} | {ma:.3f} | {mb:.3f} | {md:+.3f} [{blo:+.3f}, {bhi:+.3f}] "
              f"| {md:+.3f} [{md - hp:+.3f}, {md + hp:+.3f}] "
              f"| {mb - ma:+.3f} [{mb - ma - hw:+.3f}, {mb - ma + hw:+.3f}] |")


if __name__ == "__main__":
    main()
