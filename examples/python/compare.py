"""IBPS against a random and a Thompson-sampling strategy on the paper's grid world.

    python examples/python/compare.py          # prints the table, writes compare.png
"""

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import ibps

# The comparison, in ten lines.
curves = {}
for strategy in ["eus", "thompson", "random"]:
    rows = ibps.run(runs=8, interactions=30, seed=1, strategy=strategy, setting=strategy,
                    preset="paper", rejuvenation="resample-move",  # as when documented
                    particles=2000, thin=50, restarts=20, samples=5)
    ratio = np.array([r["true_utility"] / r["optimal_true_utility"] for r in rows]).reshape(8, 30)
    curves[strategy] = ratio.mean(axis=0)
print("strategy   after 5   after 10  after 30 judgments (mean of 8 runs, share of the optimum)")
for strategy, c in curves.items():
    print(f"{strategy:10} {c[4]:8.3f} {c[9]:9.3f} {c[29]:9.3f}")

out = sys.argv[1] if len(sys.argv) > 1 else "compare.png"
fig, ax = plt.subplots(figsize=(6, 3.5))
for strategy, c in curves.items():
    ax.plot(range(1, 31), c, label=strategy)
ax.set_xlabel("judgments")
ax.set_ylabel("utility of the answer / optimum")
ax.set_title("grid world 5x5, 8 runs each")
ax.legend()
fig.tight_layout()
fig.savefig(out, dpi=120)
print("wrote", out)
