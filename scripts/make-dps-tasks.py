#!/usr/bin/env python3
"""The tabular tasks of Dueling Posterior Sampling (Novoseller et al., UAI 2020) as ibps-mdp/1
files with their ibps-utility/1 true utilities, in benchmarks/dps/ (Python standard library only;
seeded, so rerunning it rewrites the same bytes).

    python3 scripts/make-dps-tasks.py [--out benchmarks/dps] [--experiments experiments]

It also writes the sweep files experiments/dps-*.toml (the reduced protocol of docs/peers.md),
whose teachers' rationality comes from the tasks' reward scale (below).

DPS's rewards are given per transition, R(s, a, s'), and its simulated user compares the returns
of two 50-step trajectories. ibps's utility is linear in features of the visited states, so the
RiverSwim and RandomMDP tasks are written with the state-action pair as the feature: a state of
the ibps model is (s, the pair (s_prev, a_prev) that led to it), its feature the one-hot vector
of that pair (D = S * A), the start states (s, none) have the zero vector, and the true utility is
the expected reward of each pair, r(s, a) = sum_s' P(s' | s, a) R(s, a, s'). With horizon
H = 51 an ibps trajectory s_0 ... s_50 carries the 50 pairs of DPS's 50 actions, and
<w, u> * Z_H * ||r|| is DPS's expected return (Z_H = 51 with gamma = 1). The mountain car's
reward is per state (-1 until the goal), so its features are one-hot states.

DPS's logistic user prefers trajectory 2 with probability 1 / (1 + exp(-c (R_2 - R_1))), R the
return; ibps's `rational` teacher answers "better" with probability 1 / (1 + exp(-beta z)),
z = <w*, u_new - u_best> with w* = r / ||r|| and u the state-visit features divided by Z_H. As
R_2 - R_1 = Z_H ||r|| z (in expectation over the transitions' rewards), beta = c Z_H ||r||; the
learner's noise model is the same logistic, `logistic:1/beta` (well specified).

- riverswim: 6 states, actions left / right, start in state 0; left moves left surely (reward
  5/1000 for staying in state 0 by moving left); right moves right with probability 0.35 (0.6 in
  state 0), stays with 0.6 (0.4 in state 0), moves left with 0.05; in the last state right stays
  with 0.6 (reward 1) and falls back with 0.4 (Osband, Russo and Van Roy 2013; Strehl and Littman
  2008; as in DPS's code).
- randommdp: 10 states, 5 actions, transitions and start distribution Dirichlet(1, ..., 1),
  rewards R(s, a, s') drawn from the normal-gamma model (mu = 1, lambda = 1, alpha = 1, beta = 1)
  and rescaled to [0, 1] per (s, a), as DPS's generator does, drawn here from Python's random
  with seed 2020 (not DPS's draw: its MDP is sampled afresh by numpy in each run).
- mountaincar: the simple mountain car of Wirth and Fuernkranz (2013) that DPS uses: position in
  [-1.2, 0.6], velocity in [-0.07, 0.07], actions left / none / right, force 0.001 with uniform
  noise of +-0.2 on the action, gravity 0.0023, 10 x 10 bins (DPS's), goal at position >= 0.5,
  an absorbing goal state (state 100), start uniform over the 100 bins; the transition of each
  (bin, action) is estimated from 400 points drawn uniformly in the bin (seed 2013). The reward
  is -1 in every state but the goal, 0 there: the true utility is (-1, ..., -1, 0) over the 101
  one-hot states.
"""

import argparse
import json
import math
import os
import random

RIVERSWIM_STATES = 6
RANDOM_STATES, RANDOM_ACTIONS, RANDOM_SEED = 10, 5, 2020
CAR_BINS, CAR_SAMPLES, CAR_SEED = 10, 400, 2013


def riverswim():
    """(S, A, P[s][a] = [(s', p, R)], start, names) of RiverSwim."""
    n = RIVERSWIM_STATES
    P = []
    for s in range(n):
        left = [(max(s - 1, 0), 1.0, 5 / 1000 if s == 0 else 0.0)]
        if s == 0:
            right = [(0, 0.4, 0.0), (1, 0.6, 0.0)]
        elif s == n - 1:
            right = [(s - 1, 0.4, 0.0), (s, 0.6, 1.0)]
        else:
            right = [(s - 1, 0.05, 0.0), (s, 0.6, 0.0), (s + 1, 0.35, 0.0)]
        P.append([left, right])
    return n, 2, P, [(0, 1.0)], ["left", "right"]


def dirichlet(rng, k):
    g = [rng.gammavariate(1.0, 1.0) for _ in range(k)]
    t = sum(g)
    return [x / t for x in g]


def randommdp():
    """(S, A, P, start, names) of the random MDP, drawn with RANDOM_SEED."""
    rng = random.Random(RANDOM_SEED)
    n, na = RANDOM_STATES, RANDOM_ACTIONS
    P = []
    for s in range(n):
        row = []
        for a in range(na):
            probs = dirichlet(rng, n)
            rewards = []
            for _ in range(n):
                tau = rng.gammavariate(1.0, 1.0)
                rewards.append(rng.gauss(1.0, (1.0 * tau) ** -0.5))
            lo, hi = min(rewards), max(rewards)
            rewards = [(r - lo) / (hi - lo) for r in rewards]
            row.append([(t, probs[t], rewards[t]) for t in range(n)])
        P.append(row)
    start = dirichlet(rng, n)
    return n, na, P, [(s, p) for s, p in enumerate(start)], [f"a{a}" for a in range(na)]


def pair_mdp(name, n, na, P, start, action_names):
    """The ibps model whose states are (s, previous pair), features one-hot pairs, and the true
    utility r(s, a)."""
    pairs = n * na
    index = lambda s, p: s if p is None else n + p * n + s  # noqa: E731
    n_aug = n * (pairs + 1)
    transitions = [None] * n_aug
    names = [None] * n_aug
    features = [None] * n_aug
    for p in [None] + list(range(pairs)):
        for s in range(n):
            i = index(s, p)
            rows = []
            for a in range(na):
                q = s * na + a
                acc = {}
                for t, prob, _ in P[s][a]:
                    if prob > 0:
                        acc[index(t, q)] = acc.get(index(t, q), 0.0) + prob
                rows.append([[t, pr] for t, pr in sorted(acc.items())])
            transitions[i] = rows
            if p is None:
                names[i] = f"s{s} (start)"
                features[i] = [0.0] * pairs
            else:
                ps, pa = divmod(p, na)
                names[i] = f"s{s} after s{ps} {action_names[pa]}"
                f = [0.0] * pairs
                f[p] = 1.0
                features[i] = f
    w = [sum(prob * r for _, prob, r in P[s][a]) for s in range(n) for a in range(na)]
    mdp = {
        "format": "ibps-mdp/1",
        "name": name,
        "num_states": n_aug,
        "num_actions": na,
        "state_names": names,
        "action_names": action_names,
        "start": [[index(s, None), p] for s, p in start if p > 0],
        "transitions": transitions,
        "features": features,
    }
    return mdp, w


def mountaincar():
    """The discretised simple mountain car: 100 bins and an absorbing goal, one-hot states."""
    rng = random.Random(CAR_SEED)
    lo = (-1.2, -0.07)
    hi = (0.6, 0.07)
    width = [(hi[i] - lo[i]) / CAR_BINS for i in range(2)]
    goal = CAR_BINS * CAR_BINS

    def bin_of(x, v):
        bx = min(int((x - lo[0]) / width[0]), CAR_BINS - 1)
        bv = min(int((v - lo[1]) / width[1]), CAR_BINS - 1)
        return bx * CAR_BINS + bv

    transitions = []
    for s in range(goal):
        bx, bv = divmod(s, CAR_BINS)
        rows = []
        for a in range(3):
            counts = {}
            for _ in range(CAR_SAMPLES):
                x = lo[0] + (bx + rng.random()) * width[0]
                v = lo[1] + (bv + rng.random()) * width[1]
                v += (a - 1 + rng.uniform(-0.2, 0.2)) * 0.001 + math.cos(3 * x) * (-0.0023)
                v = min(max(v, -0.07), 0.07)
                x = min(max(x + v, -1.2), 0.6)
                if x == -1.2 and v < 0:
                    v = 0.0
                t = goal if x >= 0.5 else bin_of(x, v)
                counts[t] = counts.get(t, 0) + 1
            rows.append([[t, c / CAR_SAMPLES] for t, c in sorted(counts.items())])
        transitions.append(rows)
    transitions.append([[[goal, 1.0]] for _ in range(3)])
    names = []
    for s in range(goal):
        bx, bv = divmod(s, CAR_BINS)
        names.append(
            f"x [{lo[0] + bx * width[0]:.2f}, {lo[0] + (bx + 1) * width[0]:.2f}) "
            f"v [{lo[1] + bv * width[1]:.3f}, {lo[1] + (bv + 1) * width[1]:.3f})"
        )
    names.append("goal")
    mdp = {
        "format": "ibps-mdp/1",
        "name": "dps-mountaincar",
        "num_states": goal + 1,
        "num_actions": 3,
        "state_names": names,
        "action_names": ["left", "none", "right"],
        "start": [[s, 1.0 / goal] for s in range(goal)],
        "transitions": transitions,
        "layout": {
            "rows": CAR_BINS + 1,
            "cols": CAR_BINS,
            "cells": [[CAR_BINS - 1 - (s % CAR_BINS), s // CAR_BINS] for s in range(goal)]
            + [[CAR_BINS, CAR_BINS - 1]],
        },
    }
    return mdp, [-1.0] * goal + [0.0]


STRATEGIES = ["eus", "eus-n", "mutual-information", "volume-removal", "thompson", "eu-optimal", "random"]

# task: (file stem, horizon, noise levels c, runs, interactions, what is reduced)
SWEEPS = [
    ("riverswim", 51, [1000, 1, 0.5, 0.1], 21, 200),
    ("randommdp", 51, [1000, 0.1], 21, 30),
    ("mountaincar", 50, [1], 5, 30),
]


def sweep_text(name, horizon, levels, runs, interactions, norm, strategies):
    z = horizon  # Z_H with gamma = 1
    lines = [
        f"# DPS's {name} (benchmarks/dps/, written by scripts/make-dps-tasks.py, which wrote this",
        "# file too): every ibps strategy against DPS's logistic users, the reduced protocol of",
        f"# docs/peers.md ({runs} runs of {interactions} queries, 1,000 particles, thin = 20,",
        "# restarts = 10; DPS's is 100 runs of 200 queries). The teacher's beta is c Z_H ||r||",
        f"# (Z_H = {z}, ||r|| = {norm:.6g}); the learner's noise model is the same logistic.",
        "#",
        f"#   ibps sweep experiments/dps-{name}.toml --out results/dps-{name}.jsonl --no-timing",
    ] + (
        [f"#   gzip -9 -n -k results/dps-{name}.jsonl     # the committed file is results/dps-{name}.jsonl.gz"]
        if name == "riverswim"
        else []
    ) + [
        f"#   full: ibps sweep experiments/dps-{name}.toml --runs 100 --interactions 200 \\",
        "#           --set learner.particles=10000 --set learner.thin=500 --set learner.restarts=50",
        "",
        "seed = 0",
        f"runs = {runs}",
        f"interactions = {interactions}",
        'posterior = "none"',
        "",
        "[record]",
        "alignment = true",
        "random_baseline = true",
        "",
        "[environment]",
        'kind = "file"',
        f'mdp = "../benchmarks/dps/{name}.json"',
        f'utility = "../benchmarks/dps/{name}-utility.json"',
        "",
        "[learner]",
        "particles = 1000",
        "thin = 20",
        "restarts = 10",
        f"horizon = {horizon}",
        "gamma = 1.0",
        "",
    ]
    for c in levels:
        beta = c * z * norm
        for strategy in strategies:
            lines += [
                "[[setting]]",
                f'label = "{strategy} c={c:g}"',
                f'teacher = {{ kind = "rational", beta = {beta:.6g} }}',
                f'learner = {{ strategy = "{strategy}", agent_noise = "logistic:{1 / beta:.6g}" }}',
                "",
            ]
    return "\n".join(lines)


def write(path, obj):
    with open(path, "w") as f:
        json.dump(obj, f, separators=(",", ":"))
        f.write("\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "..", "benchmarks", "dps"))
    ap.add_argument(
        "--experiments", default=os.path.join(os.path.dirname(__file__), "..", "experiments")
    )
    args = ap.parse_args()
    out = args.out
    os.makedirs(out, exist_ok=True)
    tasks = [
        ("riverswim", pair_mdp("dps-riverswim", *riverswim())),
        ("randommdp", pair_mdp("dps-randommdp", *randommdp())),
        ("mountaincar", mountaincar()),
    ]
    for name, (mdp, w) in tasks:
        write(os.path.join(out, f"{name}.json"), mdp)
        write(os.path.join(out, f"{name}-utility.json"), {"format": "ibps-utility/1", "weights": w})
        norm = math.sqrt(sum(x * x for x in w))
        print(f"{name}: {mdp['num_states']} states, {mdp['num_actions']} actions, D = {len(w)}, ||r|| = {norm:.6g}")
        for stem, horizon, levels, runs, interactions in SWEEPS:
            if stem == name:
                strategies = STRATEGIES if name != "mountaincar" else ["eus", "random"]
                text = sweep_text(stem, horizon, levels, runs, interactions, norm, strategies)
                with open(os.path.join(args.experiments, f"dps-{stem}.toml"), "w") as f:
                    f.write(text)


if __name__ == "__main__":
    main()
