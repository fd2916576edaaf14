#!/usr/bin/env python3
"""The figures of docs/peers.md: mean normalised regret and mean alignment against the number of
queries, one column per teacher (the part of a setting's label after its first word), one line
per method. Reads ibps-results/1 and botorch-baseline/1 files; BoTorch's settings are drawn in
the column --botorch-column names. Needs matplotlib (scripts/setup-botorch.sh).

    .venv-peers/bin/python scripts/plot-peers.py results/dps-riverswim.jsonl --out docs/figures/peers/dps-riverswim.png
"""

import argparse
import gzip
import json
from collections import defaultdict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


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
    return header, order, random_u, rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("files", nargs="+")
    ap.add_argument("--out", required=True)
    ap.add_argument("--title", default=None)
    ap.add_argument("--botorch-column", default=None)
    args = ap.parse_args()
    columns = defaultdict(dict)  # teacher -> method -> (t -> [regret], t -> [alignment])
    for path in args.files:
        header, order, random_u, rows = read(path)
        for r in rows:
            label = r["setting"]
            if header["format"] == "ibps-results/1":
                method, _, teacher = label.partition(" ")
            else:
                method, teacher = label, args.botorch_column or ""
            reg, ali = columns[teacher].setdefault(method, (defaultdict(list), defaultdict(list)))
            opt = r["optimal_true_utility"]
            reg[r["interaction"]].append((opt - r["true_utility"]) / (opt - random_u[label]))
            if "alignment" in r:
                ali[r["interaction"]].append(r["alignment"])
    teachers = list(columns)
    fig, axes = plt.subplots(2, len(teachers), figsize=(4.2 * len(teachers), 6.4), squeeze=False)
    for j, teacher in enumerate(teachers):
        for method, (reg, ali) in columns[teacher].items():
            ts = sorted(reg)
            style = "--" if method.startswith("botorch") else "-"
            axes[0][j].plot(ts, [sum(reg[t]) / len(reg[t]) for t in ts], style, label=method, lw=1.4)
            if ali:
                ts = sorted(ali)
                axes[1][j].plot(ts, [sum(ali[t]) / len(ali[t]) for t in ts], style, label=method, lw=1.4)
        axes[0][j].set_title(teacher or "all", fontsize=10)
        axes[0][j].set_ylabel("normalised regret (mean)")
        axes[1][j].set_ylabel("alignment cos(w_mean, w*) (mean)")
        axes[1][j].set_xlabel("queries")
        axes[0][j].set_ylim(-0.05, 1.1)
        axes[1][j].set_ylim(-0.2, 1.0)
        for a in (axes[0][j], axes[1][j]):
            a.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7, loc="upper right")
    if args.title:
        fig.suptitle(args.title)
    fig.tight_layout()
    fig.savefig(args.out, dpi=90)
    print(args.out)


if __name__ == "__main__":
    main()
