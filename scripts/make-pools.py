#!/usr/bin/env python3
"""APReL-style pools of trajectories from gymnasium's continuous control tasks, as ibps-pool/1
files with their ibps-utility/1 true utilities, in benchmarks/pools/ (seeded: the same numpy,
gymnasium and box2d give the same bytes). Needs the environment of scripts/setup-botorch.sh:

    .venv-peers/bin/python scripts/make-pools.py [--out benchmarks/pools] [--n 2000]

Each candidate is one rollout of a randomly drawn controller (below) from a seeded reset, cut at
200 steps or when the episode ends. Its 4 features are computed from the rollout and then
standardised over the pool (each column to mean 0 and standard deviation 1), as APReL and
Biyik et al. normalise theirs; the true utility is a fixed weight vector over the standardised
features, chosen by hand to say what a person would want, and the teacher judges by it.

mountaincar (MountainCarContinuous-v0): the controller pushes with the velocity's sign,
a = clip(g sign(v) + b + sigma eps, -1, 1), with g ~ U(0, 1), b ~ U(-0.5, 0.5), sigma ~ U(0, 1)
drawn per candidate and eps standard normal per step. Features:
  1. max_position: the largest position reached;
  2. mean_speed: the mean of |velocity|;
  3. effort: the mean of a^2 (what the environment's reward charges);
  4. earliness: 1 - t_goal / 200 when the goal (position >= 0.45) is reached at step t_goal, else 0.
True utility (0.3, 0.1, -0.4, 0.85): reach the goal early, with little effort.

lunarlander (LunarLanderContinuous-v3, box2d): gymnasium's heuristic controller scaled by a gain
and blurred, a = clip(g heuristic(s) + sigma eps, -1, 1), g ~ U(0, 1.5), sigma ~ U(0, 1).
Features:
  1. distance: the mean distance to the landing pad (the origin of the state's x, y);
  2. tilt: the mean of |angle|;
  3. fuel: the mean of |main| + |lateral| engine commands;
  4. outcome: +1 landed (the episode ends at rest), -1 crashed or flew off, 0 still flying at 200.
True utility (-0.4, -0.3, -0.15, 0.85): land, near the pad, upright, with little fuel.
"""

import argparse
import json
import math
import os

import gymnasium as gym
import numpy as np
from gymnasium.envs.box2d.lunar_lander import heuristic

STEPS = 200
SEED = 2024


def mountaincar(rng, n):
    env = gym.make("MountainCarContinuous-v0")
    rows = []
    for i in range(n):
        g, b, sigma = rng.uniform(0, 1), rng.uniform(-0.5, 0.5), rng.uniform(0, 1)
        (x, v), _ = env.reset(seed=int(SEED + i))
        xs, vs, effort, t_goal = [x], [abs(v)], [], None
        for t in range(STEPS):
            a = float(np.clip(g * np.sign(v) + b + sigma * rng.standard_normal(), -1, 1))
            (x, v), _, terminated, truncated, _ = env.step(np.array([a], dtype=np.float32))
            xs.append(x)
            vs.append(abs(v))
            effort.append(a * a)
            if x >= 0.45 and t_goal is None:
                t_goal = t + 1
            if terminated or truncated:
                break
        earliness = 1 - t_goal / STEPS if t_goal is not None else 0.0
        rows.append([max(xs), float(np.mean(vs)), float(np.mean(effort)), earliness])
    return rows, ["max_position", "mean_speed", "effort", "earliness"], [0.3, 0.1, -0.4, 0.85]


def lunarlander(rng, n):
    env = gym.make("LunarLanderContinuous-v3")
    rows = []
    for i in range(n):
        g, sigma = rng.uniform(0, 1.5), rng.uniform(0, 1)
        s, _ = env.reset(seed=int(SEED + i))
        dist, tilt, fuel, outcome = [], [], [], 0.0
        for _ in range(STEPS):
            a = np.clip(g * np.asarray(heuristic(env.unwrapped, s)) + sigma * rng.standard_normal(2), -1, 1)
            s, r, terminated, truncated, _ = env.step(a.astype(np.float32))
            dist.append(math.hypot(s[0], s[1]))
            tilt.append(abs(s[4]))
            fuel.append(abs(a[0]) + abs(a[1]))
            if terminated:
                outcome = 1.0 if r == 100 else -1.0
                break
            if truncated:
                break
        rows.append([float(np.mean(dist)), float(np.mean(tilt)), float(np.mean(fuel)), outcome])
    return rows, ["distance", "tilt", "fuel", "outcome"], [-0.4, -0.3, -0.15, 0.85]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    here = os.path.dirname(os.path.abspath(__file__))
    ap.add_argument("--out", default=os.path.join(here, "..", "benchmarks", "pools"))
    ap.add_argument("--n", type=int, default=2000)
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    for name, make in [("mountaincar", mountaincar), ("lunarlander", lunarlander)]:
        rng = np.random.default_rng(SEED)
        rows, names, w = make(rng, args.n)
        x = np.array(rows)
        raw_mean, raw_std = x.mean(axis=0), x.std(axis=0)
        z = (x - raw_mean) / raw_std
        pool = {
            "format": "ibps-pool/1",
            "features": [[round(float(v), 6) for v in row] for row in z],
            "ids": [f"{name}-{i}" for i in range(args.n)],
            "feature_names": names,
        }
        with open(os.path.join(args.out, f"{name}.json"), "w") as f:
            json.dump(pool, f, separators=(",", ":"))
            f.write("\n")
        with open(os.path.join(args.out, f"{name}-utility.json"), "w") as f:
            json.dump({"format": "ibps-utility/1", "weights": w}, f)
            f.write("\n")
        u = z @ (np.array(w) / np.linalg.norm(w))
        print(
            f"{name}: {args.n} candidates; raw means {np.round(raw_mean, 4).tolist()}, "
            f"sds {np.round(raw_std, 4).tolist()}; true utility max {u.max():.4f} mean {u.mean():.4f}; "
            f"last feature's values {sorted(set(np.round(x[:, 3], 2).tolist()))[:5]}..."
        )


if __name__ == "__main__":
    main()
