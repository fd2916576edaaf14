"""Teach a Box2D lander by preference: LunarLanderContinuous from gymnasium.

600 behaviours are rolled out (``ibps.gymnasium.rollouts``) for at most 300 steps: gymnasium's
own heuristic lander with a random bias and random noise on its engines, drawn per rollout
(``make_policy``), from nearly the heuristic's landings to wild flights; each is described by
four features:

- ``distance``: how far from the landing pad the lander ended, ``sqrt(x^2 + y^2)`` in the
  environment's units (the pad is at the origin);
- ``crashed``: 1 when the episode ended in a crash (the body touched the ground, or the lander
  left the screen), else 0;
- ``fuel``: the mean engine throttle, in [0, 2] (main plus side engine);
- ``speed``: the lander's final speed ``sqrt(vx^2 + vy^2)``.

A simulated teacher who wants the lander near the pad, in one piece, slow and with little fuel
(``w* = (-1, -1, -0.3, -0.5)``, the paper's noise model with M = 1/4) teaches the learner, 21 runs of 30 judgments for
each of EUS, Thompson sampling, mutual information and random queries; the script writes the
pool (``pools/lunarlander.npy``, ``pools/lunarlander-utility.json``) and plots the curves.

    pip install ./python "gymnasium[box2d]>=1.0" matplotlib
    python examples/python/pool_lunarlander.py      # about 15 s on two cores
"""

from __future__ import annotations

import os
import sys

import numpy as np

import ibps
import ibps.gymnasium

HERE = os.path.dirname(os.path.abspath(__file__))
HORIZON = 300
W_STAR = [-1.0, -1.0, -0.3, -0.5]
NAMES = ["distance", "crashed", "fuel", "speed"]


def features(t: ibps.gymnasium.Trajectory) -> list[float]:
    x, y, vx, vy = t.observations[-1, :4]
    crashed = t.terminated and len(t.rewards) > 0 and t.rewards[-1] <= -100
    a = np.clip(t.actions, -1.0, 1.0)
    throttle = np.where(a[:, 0] > 0, a[:, 0], 0.0) + np.where(np.abs(a[:, 1]) > 0.5, np.abs(a[:, 1]), 0.0)
    return [float(np.hypot(x, y)), 1.0 if crashed else 0.0, float(throttle.mean()), float(np.hypot(vx, vy))]


def positions(t: ibps.gymnasium.Trajectory) -> np.ndarray:
    """The lander's (x, y), every third step: the page animates it."""
    return t.observations[::3, :2].astype(float)


def perturbed_heuristic(env, rng: np.random.Generator):
    """gymnasium's heuristic controller with a bias (standard deviation 0.5) and noise (standard
    deviation up to 1.5) on both engines, drawn for this rollout."""
    from gymnasium.envs.box2d.lunar_lander import heuristic

    bias = rng.normal(0.0, 0.5, size=2)
    noise = rng.uniform(0.0, 1.5)

    def act(obs):
        a = np.asarray(heuristic(env.unwrapped, obs), dtype=float)
        return np.clip(a + bias + noise * rng.standard_normal(2), -1.0, 1.0).astype(np.float32)

    return act


def make_pool(n: int = 600, seed: int = 0) -> ibps.Pool:
    import gymnasium as gym

    env = gym.make("LunarLanderContinuous-v3", max_episode_steps=HORIZON)
    return ibps.gymnasium.rollouts(
        env, n, features, HORIZON, seed=seed, make_policy=perturbed_heuristic,
        feature_names=NAMES, positions=positions,
    )


def main() -> None:
    from _pool_study import write_and_study

    pool = make_pool()
    print(f"{len(pool)} behaviours; crashed: {int(pool.features[:, 1].sum())}")
    write_and_study(pool, "lunarlander", W_STAR, "LunarLanderContinuous-v3", HERE)


if __name__ == "__main__":
    sys.path.insert(0, HERE)
    main()
