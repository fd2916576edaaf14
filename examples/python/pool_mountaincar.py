"""Teach a continuous-control robot by preference: MountainCarContinuous from gymnasium.

1,000 behaviours are rolled out with random linear policies (``ibps.gymnasium.rollouts``) and each
is described by four features:

- ``height``: how far up the right hill the car got, ``(max x + 1.2) / 1.8`` (0 at the left wall,
  1 at the right edge; the flag is at 0.917);
- ``flag``: 1 when the car reached the flag (the episode terminated), else 0;
- ``time``: the steps it took, over the horizon (1 when it never arrived);
- ``effort``: the mean absolute force, in [0, 1].

A simulated teacher who wants the flag, soon and with little effort (``w* = (0.5, 1, -0.6,
-0.4)``, answering with the paper's noise model, M = 1/4) teaches the learner, 21 runs of 30
judgments for each of EUS, Thompson sampling, mutual information and random queries; the script
writes the pool (``pools/mountaincar.npy``, its true utility ``pools/mountaincar-utility.json``)
and plots the learning curves, normalised from the pool's mean (0) to its best candidate (1).

    pip install ./python "gymnasium>=1.0" matplotlib
    python examples/python/pool_mountaincar.py      # about 15 s on two cores
"""

from __future__ import annotations

import os
import sys

import numpy as np

import ibps
import ibps.gymnasium

HERE = os.path.dirname(os.path.abspath(__file__))
HORIZON = 400
W_STAR = [0.5, 1.0, -0.6, -0.4]
NAMES = ["height", "flag", "time", "effort"]


def features(t: ibps.gymnasium.Trajectory) -> list[float]:
    x = t.observations[:, 0]
    return [
        (x.max() + 1.2) / 1.8,
        1.0 if t.terminated else 0.0,
        len(t.actions) / HORIZON,
        float(np.abs(t.actions).mean()),
    ]


def positions(t: ibps.gymnasium.Trajectory) -> np.ndarray:
    """The car on the hill, ``(x, sin 3x)``, every fifth step: the page animates it."""
    x = t.observations[::5, 0]
    return np.stack([x, np.sin(3 * x)], axis=1)


def make_pool(n: int = 1000, seed: int = 0) -> ibps.Pool:
    import gymnasium as gym

    env = gym.make("MountainCarContinuous-v0", max_episode_steps=HORIZON)
    return ibps.gymnasium.rollouts(
        env, n, features, HORIZON, seed=seed, feature_names=NAMES, positions=positions
    )


def main() -> None:
    from _pool_study import write_and_study

    pool = make_pool()
    print(f"{len(pool)} behaviours; reached the flag: {int(pool.features[:, 1].sum())}")
    write_and_study(pool, "mountaincar", W_STAR, "MountainCarContinuous-v0", HERE)


if __name__ == "__main__":
    sys.path.insert(0, HERE)
    main()
