#!/usr/bin/env python3
"""The tables of docs/peers.md from results files (Python standard library only).

    python3 scripts/peers-table.py results/dps-riverswim.jsonl [more.jsonl ...] \\
        [--budgets 10,30,100,200] [--reference eus] [--versus "eus softmax beta=2"] [--speed]

Reads ibps-results/1 files (ibps sweep) and botorch-baseline/1 files
(scripts/botorch_baseline.py) alike. Per setting and budget t (an interaction number) it prints
the mean over runs, with a 95% percentile bootstrap interval (10,000 resamples of the runs, the
method `ibps table` uses; seeded, so the tables are reproducible), of:

- the normalised regret (optimal - u_t) / (optimal - random): 0 is the optimum, 1 the uniformly
  random behaviour, from the header's `random_true_utility`; u_t = `true_utility` at t;
- the alignment cos(posterior mean, w*) (`alignment`).

With --reference WORD it adds the difference of each setting's normalised regret from the
reference setting's at the same budget: the setting whose label has WORD in place of the label's
first word (for "thompson c=1" and --reference eus, "eus c=1"), in the same file, paired by run
(common random numbers); for the settings of other files (BoTorch's), the setting --versus
names, unpaired (each side resampled on its own). An interval that contains 0 reads "not shown to
differ". With --speed it prints the mean `select_ms` and `update_ms` per setting instead.
"""

import argparse
import gzip
import json
import random
from collections import defaultdict

RESAMPLES = 10_000


def read(path):
    opener = gzip.open if path.endswith(".gz") else open
    with opener(path, "rt") as f:
        header = json.loads(f.readline())["header"]
        rows = [json.loads(line) for line in f if line.strip() and not line.startswith('{"failed"')]
    if header["format"] == "ibps-results/1":
        random_u = {s["label"]: s.get("random_true_utility") for s in header["settings"]}
        order = [s["label"] for s in header["settings"]]
    else:
        random_u = {header["label"]: header["random_true_utility"]}
        order = [header["label"]]
    data = defaultdict(dict)  # label -> run -> {t: row}
    for r in rows:
        data[r["setting"]].setdefault(r["run"], {})[r["interaction"]] = r
    return path, order, random_u, data


def bootstrap(xs, seed, paired_with=None):
    """Mean and 95% percentile interval of xs (or of xs - paired_with, run by run)."""
    rng = random.Random(seed)
    n = len(xs)
    means = sorted(sum(xs[rng.randrange(n)] for _ in range(n)) / n for _ in range(RESAMPLES))
    return sum(xs) / n, means[int(0.025 * RESAMPLES)], means[int(0.975 * RESAMPLES) - 1]


def unpaired_difference(a, b, seed):
    rng = random.Random(seed)
    na, nb = len(a), len(b)
    diffs = sorted(
        sum(a[rng.randrange(na)] for _ in range(na)) / na
        - sum(b[rng.randrange(nb)] for _ in range(nb)) / nb
        for _ in range(RESAMPLES)
    )
    return sum(a) / na - sum(b) / nb, diffs[int(0.025 * RESAMPLES)], diffs[int(0.975 * RESAMPLES) - 1]


def fmt(m, lo, hi, digits=3):
    return f"{m:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def series(data, random_u, label, t, metric):
    out = {}
    for run, by_t in sorted(data[label].items()):
        r = by_t.get(t)
        if r is None:
            continue
        if metric == "regret":
            opt, rnd = r["optimal_true_utility"], random_u[label]
            out[run] = (opt - r["true_utility"]) / (opt - rnd)
        else:
            out[run] = r["alignment"]
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("files", nargs="+")
    ap.add_argument("--budgets", default="10,30,100,200")
    ap.add_argument("--reference", default=None)
    ap.add_argument("--versus", default=None)
    ap.add_argument("--speed", action="store_true")
    args = ap.parse_args()
    files = [read(p) for p in args.files]
    if args.speed:
        print("| setting | runs | select_ms | update_ms |")
        print("| --- | --- | --- | --- |")
        for _, order, _, data in files:
            for label in order:
                rows = [r for by_t in data[label].values() for r in by_t.values()]
                s = sum(r["select_ms"] for r in rows) / len(rows)
                u = sum(r["update_ms"] for r in rows) / len(rows)
                print(f"| {label} | {len(data[label])} | {s:.2f} | {u:.2f} |")
        return
    budgets = [int(b) for b in args.budgets.split(",")]
    ap_versus = args.versus
    for metric in ["regret", "alignment"]:
        title = "normalised regret (0 optimal, 1 random)" if metric == "regret" else "alignment cos(w_mean, w*)"
        print(f"\n{title}, mean [95% percentile bootstrap interval] over runs\n")
        cols = []
        for _, order, _, data in files:
            t_max = max(max(by_t) for runs in data.values() for by_t in runs.values())
            cols = sorted(set(cols) | {b for b in budgets if b <= t_max})
        print("| setting | runs | " + " | ".join(f"t = {b}" for b in cols) + " |")
        print("| --- | --- | " + " | ".join("---" for _ in cols) + " |")
        for _, order, random_u, data in files:
            for label in order:
                if metric == "alignment" and not any(
                    "alignment" in r for by_t in data[label].values() for r in by_t.values()
                ):
                    continue
                cells = []
                for b in cols:
                    s = series(data, random_u, label, b, metric)
                    cells.append(fmt(*bootstrap(list(s.values()), b)) if s else "")
                print(f"| {label} | {len(data[label])} | " + " | ".join(cells) + " |")
        if metric == "regret" and args.reference is not None:
            print(f"\nnormalised regret minus the reference's (`{args.reference}` at the same teacher; negative: lower regret)\n")
            print("| setting | reference | pairing | " + " | ".join(f"t = {b}" for b in cols) + " |")
            print("| --- | --- | --- | " + " | ".join("---" for _ in cols) + " |")
            for _, order, random_u, data in files:
                for label in order:
                    rest = label.split(" ", 1)[1] if " " in label else ""
                    ref_label = f"{args.reference} {rest}"
                    if ref_label in order and ref_label != label:
                        ref_data, ref_random, paired = data, random_u, True
                    elif ref_label not in order and ap_versus is not None:
                        ref_label = ap_versus
                        hits = [(d, r) for _, o, r, d in files if ap_versus in o]
                        if not hits or hits[0][0] is data:
                            continue
                        (ref_data, ref_random), paired = hits[0], False
                    else:
                        continue
                    cells = []
                    for b in cols:
                        s = series(data, random_u, label, b, metric)
                        r = series(ref_data, ref_random, ref_label, b, metric)
                        if not s or not r:
                            cells.append("")
                        elif paired:
                            runs = sorted(set(s) & set(r))
                            cells.append(fmt(*bootstrap([s[k] - r[k] for k in runs], b)))
                        else:
                            cells.append(fmt(*unpaired_difference(list(s.values()), list(r.values()), b)))
                    print(
                        f"| {label} | {ref_label} | {'paired' if paired else 'unpaired'} | "
                        + " | ".join(cells)
                        + " |"
                    )

if __name__ == "__main__":
    main()
