#!/usr/bin/env python3
"""Plots the proposal study (crates/ibps/examples/proposal_study.rs): for each proposal, the RMS
angle between a chain's mean direction and the long-run truth, and the effective sample size of
the projection on the true mean direction per CPU-second, against the CPU-seconds of a chain.

    cargo run --release -p ibps --example proposal_study
    python3 scripts/plot-proposal-study.py results/proposal-study.csv docs/figures/proposal-study.png
"""
import csv
import math
import statistics
import sys
from collections import defaultdict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker  # noqa: E402


def main():
    src = sys.argv[1] if len(sys.argv) > 1 else "results/proposal-study.csv"
    out = sys.argv[2] if len(sys.argv) > 2 else "docs/figures/proposal-study.png"
    rows = defaultdict(list)
    with open(src) as f:
        for r in csv.DictReader(f):
            rows[(r["proposal"], int(r["thin"]))].append(r)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for proposal, marker in (("paper", "o"), ("adaptive", "s")):
        thins = sorted(t for p, t in rows if p == proposal)
        cpu, rms, ess_rate = [], [], []
        for t in thins:
            rs = rows[(proposal, t)]
            c = float(rs[0]["cpu_s"])
            cpu.append(c)
            rms.append(math.sqrt(statistics.fmean(float(r["angle_deg"]) ** 2 for r in rs)))
            ess_rate.append(statistics.median(float(r["ess"]) for r in rs) / c)
        ax1.plot(cpu, rms, marker=marker, label=proposal)
        ax2.plot(cpu, ess_rate, marker=marker, label=proposal)
        for x, y, t in zip(cpu, rms, thins):
            ax1.annotate(f"thin {t}", (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
        for x, y, t in zip(cpu, ess_rate, thins):
            ax2.annotate(f"thin {t}", (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
    for ax in (ax1, ax2):
        ax.set_xscale("log")
        ax.set_xlabel("CPU-seconds per chain (1,000 kept states)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    ax1.set_yscale("log")
    ax1.yaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
    ax1.yaxis.set_minor_formatter(matplotlib.ticker.ScalarFormatter())
    ax1.set_ylabel("RMS angle of the mean direction to the truth (degrees)")
    ax1.set_title("accuracy against CPU time")
    ax2.set_ylabel("ESS of <w, truth> per CPU-second (median)")
    ax2.set_title("effective samples per CPU-second")
    fig.suptitle("60 judgments in R^25 (simulated grid-world session), 16 chains per point")
    fig.tight_layout()
    fig.savefig(out, dpi=120, bbox_inches="tight")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
