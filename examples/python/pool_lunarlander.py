"""Teach a Box2D lander by preference: LunarLanderContinuous from gymnasium.

600 behaviours are rolled out with random linear policies (``ibps.gymnasium.rollouts``) for at
most 300 steps and each is described by four features:

- ``distance``: how far from the landing pad the lander ended, ``sqrt(x^2 + y^2)`` in the
  environment's units (the pad is at the origin);
- ``landed``: 1 when the episode ended with the lander at rest and not crashed, else 0;
- ``fuel``: the mean engine throttle, in [0, 2] (main plus side engine);
- ``speed``: the lander's final speed ``sqrt(vx^2 + vy^2)``.

A simulated teacher who wants a soft landing on the pad with little fuel (``w* = (-1, 1, -0.3,
-0.5)``, the paper's noise model with M = 1/4) teaches the learner, 21 runs of 30 judgments for
each of EUS, Thompson sampling, mutual information and random queries; the script writes the
pool (``pools/lunarlander.npy``, ``pools/lunarlander-utility.json``) and plots the curves.

    pip install ./python "gymnasium[box2d]>=1.0" matplotlib
    python examples/python/pool_lunarlander.py      # about two minutes on two cores
"""

from __future__ import annotations

import json
import os
import sys

import numpy as np

import ibps
import ibps.gymnasium

HERE = os.path.dirname(os.path.abspath(__file__))
HORIZON = 300
W_STAR = [-1.0, 1.0, -0.3, -0.5]
NAMES = ["distance", "landed", "fuel", "speed"]


def features(t: ibps.gymnasium.Trajectory) -> list[float]:
    x, y, vx, vy = t.observations[-1, :4]
    crashed = len(t.rewards) > 0 and t.rewards[-1] <= -100
    landed = t.terminated and not crashed
    a = np.clip(t.actions, -1.0, 1.0)
    throttle = np.where(a[:, 0] > 0, a[:, 0], 0.0) + np.where(np.abs(a[:, 1]) > 0.5, np.abs(a[:, 1]), 0.0)
    return [float(np.hypot(x, y)), 1.0 if landed else 0.0, float(throttle.mean()), float(np.hypot(vx, vy))]


def positions(t: ibps.gymnasium.Trajectory) -> np.ndarray:
    """The lander's (x, y), every third step: the page animates it."""
    return t.observations[::3, :2].astype(float)


def make_pool(n: int = 600, seed: int = 0) -> ibps.Pool:
    import gymnasium as gym

    env = gym.make("LunarLanderContinuous-v3", max_episode_steps=HORIZON)
    return ibps.gymnasium.rollouts(
        env, n, features, HORIZON, seed=seed, feature_names=NAMES, positions=positions
    )


def main() -> None:
    from _pool_study import study

    pool = make_pool()
    os.makedirs(os.path.join(HERE, "pools"), exist_ok=True)
    pool.save(os.path.join(HERE, "pools", "lunarlander.npy"))
    pool.save(os.path.join(HERE, "pools", "lunarlander.json"))
    with open(os.path.join(HERE, "pools", "lunarlander-utility.json"), "w") as f:
        json.dump({"format": "ibps-utility/1", "weights": W_STAR}, f)
    f = pool.features
    print(f"{len(pool)} behaviours; landed: {int(f[:, 1].sum())}")
    study(pool, W_STAR, "LunarLanderContinuous-v3", os.path.join(HERE, "pool-lunarlander.png"))


if __name__ == "__main__":
    sys.path.insert(0, HERE)
    main()
