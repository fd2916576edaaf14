"""The learning study the pool examples share: a simulated teacher teaches a learner over a pool,
21 runs of 30 judgments per strategy, and the curves are plotted with bootstrap bands."""

from __future__ import annotations

from typing import Sequence

import numpy as np

import ibps

STRATEGIES = ["eus", "thompson", "mutual-information", "random"]
RUNS, INTERACTIONS = 21, 30
# Lighter than the paper's 10,000 particles and thin 500: the pools have 4 features.
# The settings the documented study ran with: the paper's, renewed by resample-move.
SETTINGS = dict(preset="paper", rejuvenation="resample-move", particles=2000, thin=50, restarts=20)


def normalised_curves(pool: ibps.Pool, w_star: Sequence[float], strategy: str) -> np.ndarray:
    """Runs x interactions of (u - mean) / (best - mean), u the answer's true utility."""
    rows = ibps.run(pool=pool, utility=list(w_star), runs=RUNS, interactions=INTERACTIONS,
                    seed=1, strategy=strategy, setting=strategy, **SETTINGS)
    w = np.asarray(w_star, dtype=float) / np.linalg.norm(w_star)
    values = pool.features @ w
    mean, best = values.mean(), values.max()
    u = np.array([r["true_utility"] for r in rows]).reshape(RUNS, INTERACTIONS)
    return (u - mean) / (best - mean)


def bootstrap_band(curves: np.ndarray, seed: int = 0, resamples: int = 2000):
    """The 95% percentile-bootstrap interval of the mean over runs, at every interaction."""
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, curves.shape[0], size=(resamples, curves.shape[0]))
    means = curves[idx].mean(axis=1)
    return np.percentile(means, 2.5, axis=0), np.percentile(means, 97.5, axis=0)


def write_and_study(pool: ibps.Pool, name: str, w_star: Sequence[float], title: str, here: str) -> None:
    """Writes the pool's features to ``pools/NAME.npy`` beside the examples (``pool.save`` to a
    ``.json`` name would keep the media too), its true utility to ``pools/NAME-utility.json``,
    then runs the study into ``pool-NAME.png``."""
    import json
    import os

    folder = os.path.join(here, "pools")
    os.makedirs(folder, exist_ok=True)
    pool.save(os.path.join(folder, f"{name}.npy"))
    with open(os.path.join(folder, f"{name}-utility.json"), "w") as f:
        json.dump({"format": "ibps-utility/1", "weights": list(w_star)}, f)
    study(pool, w_star, title, os.path.join(here, f"pool-{name}.png"))


def study(pool: ibps.Pool, w_star: Sequence[float], title: str, out_png: str) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves = {s: normalised_curves(pool, w_star, s) for s in STRATEGIES}
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    t = np.arange(1, INTERACTIONS + 1)
    for s, c in curves.items():
        lo, hi = bootstrap_band(c)
        ax.plot(t, c.mean(axis=0), label=s)
        ax.fill_between(t, lo, hi, alpha=0.2)
    ax.set_xlabel("judgments")
    ax.set_ylabel("true utility of the answer\n(pool mean = 0, best candidate = 1)")
    ax.set_title(f"{title}: {len(pool)} candidates, {RUNS} runs, 95% bootstrap bands")
    ax.set_ylim(min(-0.1, min(c.mean(axis=0).min() for c in curves.values())), 1.05)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.savefig(out_png, dpi=120, bbox_inches="tight")
    for s, c in curves.items():
        m = c.mean(axis=0)
        print(f"{s:20} after 5: {m[4]:.3f}  10: {m[9]:.3f}  30: {m[29]:.3f}")
    print(f"figure written to {out_png}")
    return curves
