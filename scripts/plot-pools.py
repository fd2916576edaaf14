#!/usr/bin/env python3
"""The figure of docs/pools.md from results/pools.jsonl: per pool, the mean normalised true
utility of the learner's answer, (u - pool mean) / (pool best - pool mean), against the number of
judgments, per strategy, with 95% percentile-bootstrap bands over runs (2,000 resamples, seed 0).

    python3 scripts/plot-pools.py results/pools.jsonl docs/figures/pools.png
"""
import json
import sys
from collections import defaultdict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def main(path, out):
    with open(path) as f:
        header = json.loads(f.readline())["header"]
        rows = [json.loads(line) for line in f if line.strip()]
    settings = {s["label"]: s for s in header["settings"]}
    curves = defaultdict(lambda: defaultdict(list))
    for r in rows:
        s = settings[r["setting"]]
        lo, hi = s["random_true_utility"], r["optimal_true_utility"]
        curves[r["setting"]][r["run"]].append((r["interaction"], (r["true_utility"] - lo) / (hi - lo)))
    pools = sorted({label.split(" ")[0] for label in settings}, reverse=True)
    fig, axes = plt.subplots(1, len(pools), figsize=(5.2 * len(pools), 3.8), sharey=True)
    rng = np.random.default_rng(0)
    for ax, pool in zip(np.atleast_1d(axes), pools):
        for label in settings:
            if not label.startswith(pool + " "):
                continue
            runs = np.array([[v for _, v in sorted(c)] for c in curves[label].values()])
            idx = rng.integers(0, runs.shape[0], size=(2000, runs.shape[0]))
            means = runs[idx].mean(axis=1)
            t = np.arange(1, runs.shape[1] + 1)
            ax.plot(t, runs.mean(axis=0), label=label.split(" ", 1)[1])
            ax.fill_between(t, np.percentile(means, 2.5, axis=0), np.percentile(means, 97.5, axis=0), alpha=0.2)
        name = settings[next(lb for lb in settings if lb.startswith(pool + " "))]["environment_name"]
        ax.set_title(f"{pool}: {name.split('(')[-1].rstrip(')')}, {runs.shape[0]} runs", fontsize=10)
        ax.set_xlabel("judgments")
        ax.grid(alpha=0.3)
        ax.set_ylim(-0.6, 1.05)
    np.atleast_1d(axes)[0].set_ylabel("true utility of the answer\n(pool mean = 0, best candidate = 1)")
    np.atleast_1d(axes)[-1].legend(loc="lower right")
    fig.savefig(out, dpi=120, bbox_inches="tight")
    print(f"wrote {out}")


if __name__ == "__main__":
    main(*sys.argv[1:3])
