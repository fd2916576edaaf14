"""How many answers a sparse-reward teacher needs on gymnasium's tabular tasks, with the defaults.

For each task (FrozenLake 4x4 and 8x8, slippery; CliffWalking; Taxi) and seed, a learner plans in
the task's own model (``ibps.Mdp.from_gymnasium``, one-hot features; ``taxi-features`` is Taxi with
five features that describe the task, ``taxi_features`` below, and ``frozenlake8-features``
FrozenLake 8x8 with one feature per map letter; ``*-nearness`` the grid's nearness features,
``nearness_features`` below); each demonstration is played in gymnasium itself
for the task's time limit, and the teacher judges it by gymnasium's own reward: "better" when its
return beats the best demonstration's, "worse" when it falls short, "can't tell" on a tie
(two failed FrozenLake episodes, say). After each answer the learner's answer (``best_policy``) is
played in gymnasium episodes; the task is **solved** at the first answer whose success rate (the
episode ends at the goal: FrozenLake's G, CliffWalking's corner, Taxi's drop-off) is at least 0.9
of the best policy's (the one most likely to succeed within the episode's steps, by backward
induction on the task's own model ``env.unwrapped.P``: ``most_likely_to_succeed`` below), both
estimated on the same episode seeds. Run from the repository's root after
``pip install ./python gymnasium matplotlib``:

    python examples/python/gymnasium_table.py                    # the table, 10 seeds, 30 answers
    python examples/python/gymnasium_table.py --seeds 3 --tasks frozenlake4 --set gamma=0.99

``--set KEY=VALUE`` passes learner settings (numbers or names) over the defaults; ``--figure
FILE.png`` plots the share of seeds solved against the answers. ``--against KEY=VALUE`` runs
every seed a second time with those settings over the ``--set`` ones instead, and prints the
paired difference in answers to solve (an unsolved run counts as one more than the answers; the
mean of the per-seed differences, second minus first, with a 95% percentile bootstrap).
"""

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np

import ibps

# Each task's ids, newest first (gymnasium renames versions).
TASKS = {
    "frozenlake4": (["FrozenLake-v1"], {"map_name": "4x4", "is_slippery": True}),
    "frozenlake8": (["FrozenLake-v1"], {"map_name": "8x8", "is_slippery": True}),
    "cliffwalking": (["CliffWalking-v1", "CliffWalking-v0"], {}),
    "taxi": (["Taxi-v4", "Taxi-v3"], {}),
    "taxi-features": (["Taxi-v4", "Taxi-v3"], {}),
    "frozenlake8-features": (["FrozenLake-v1"], {"map_name": "8x8", "is_slippery": True}),
    "frozenlake4-nearness": (["FrozenLake-v1"], {"map_name": "4x4", "is_slippery": True}),
    "frozenlake8-nearness": (["FrozenLake-v1"], {"map_name": "8x8", "is_slippery": True}),
    "cliffwalking-nearness": (["CliffWalking-v1", "CliffWalking-v0"], {}),
}
def taxi_features(env):
    """Five features that describe the Taxi task (the same as ``ibps mdp taxi``'s), from the
    state's (row, col, passenger, destination), passenger 4 riding in the taxi: delivered,
    in the taxi, waiting where the taxi is, in the taxi at the destination, waiting."""
    landmarks = [tuple(loc) for loc in env.unwrapped.locs]  # R, G, Y, B as (row, col)
    rows = []
    for s in range(env.unwrapped.observation_space.n):
        r, c, p, d = env.unwrapped.decode(s)
        delivered, in_taxi = p == d, p == 4
        waiting = p < 4 and not delivered
        rows.append([delivered, in_taxi, waiting and landmarks[p] == (r, c),
                     in_taxi and landmarks[d] == (r, c), waiting])
    return np.array(rows, dtype=float)


def map_features(env):
    """One feature per letter of FrozenLake's map (S start, F frozen, H hole, G goal): which
    kind of cell the state is."""
    letters = [c.decode() for row in env.unwrapped.desc for c in row]
    return np.array([[float(x == k) for k in "SFHG"] for x in letters])


def nearness_features(env, decay=0.5):
    """The grid's nearness features (those of the web page's grid, docs/teach.md): one per
    cell, ``decay ** d`` with ``d`` the Manhattan distance between the state's cell and that
    cell. They know the map's shape only, not what its cells are."""
    n = env.unwrapped.observation_space.n
    cols = env.unwrapped.shape[1] if hasattr(env.unwrapped, "shape") else len(env.unwrapped.desc[0])
    rc = np.array([divmod(s, cols) for s in range(n)])
    d = np.abs(rc[:, None, :] - rc[None, :, :]).sum(axis=2)
    return decay ** d.astype(float)


# Tasks whose learner plans with features other than one-hot.
FEATURES = {
    "taxi-features": taxi_features,
    "frozenlake8-features": map_features,
    "frozenlake4-nearness": nearness_features,
    "frozenlake8-nearness": nearness_features,
    "cliffwalking-nearness": nearness_features,
}
# CliffWalking has no time limit of its own.
DEFAULT_HORIZON = 100


def make(task):
    names, kwargs = TASKS[task]
    for name in names:
        if name in gym.registry:
            return gym.make(name, **kwargs)
    raise SystemExit(f"none of {names} is registered in this gymnasium")


def horizon_of(env):
    return env.spec.max_episode_steps or DEFAULT_HORIZON


def play(env, behaviour, horizon, seed):
    """Plays a behaviour (``"random"`` or one action per state) for at most ``horizon`` steps:
    the visited states, padded with the last one after the episode ends, and the return."""
    state, _ = env.reset(seed=int(seed))
    rng = np.random.default_rng(seed)
    states, ret, success = [state], 0.0, False
    while len(states) < horizon:
        if isinstance(behaviour, str):
            action = int(rng.integers(env.action_space.n))
        elif np.ndim(behaviour) == 2:  # one policy per step
            action = int(behaviour[len(states) - 1][state])
        else:
            action = int(behaviour[state])
        state, reward, terminated, truncated, _ = env.step(action)
        ret += float(reward)
        states.append(state)
        if terminated or truncated:
            # CliffWalking ends only at the goal; FrozenLake and Taxi pay on success alone
            success = terminated and (reward > 0 or env.spec.id.startswith("CliffWalking"))
            states += [state] * (horizon - len(states))
            break
    return np.array(states), ret, success


def most_likely_to_succeed(env, steps):
    """The policy most likely to succeed within ``steps`` actions (backward induction on the
    task's own model, ``env.unwrapped.P``): one action per state for each step, row t for the
    t-th action, since the best action can change with the steps left. No policy, and so none
    the learner can give, succeeds more often within the episode's steps."""
    P = env.unwrapped.P
    n_s, n_a = len(P), len(P[0])
    cliff = env.spec.id.startswith("CliffWalking")
    win, move = np.zeros((n_s, n_a)), np.zeros((n_s, n_a, n_s))
    for s in range(n_s):
        for a in range(n_a):
            for p, t, r, done in P[s][a]:
                if done:
                    win[s, a] += p if (r > 0 or cliff) else 0.0
                else:
                    move[s, a, t] += p
    v, rows = np.zeros(n_s), []
    for _ in range(steps):
        q = win + move @ v
        rows.append(q.argmax(axis=1))
        v = q.max(axis=1)
    return np.array(rows[::-1])


def success_rate(env, behaviour, horizon, episodes):
    return statistics.fmean(play(env, behaviour, horizon, 50_000 + e)[2] for e in range(episodes))


def teach(task, seed, answers, settings, episodes):
    env = make(task)
    horizon = horizon_of(env)
    features = FEATURES.get(task)
    mdp = ibps.Mdp.from_gymnasium(env, features=None if features is None else features(env))
    s_opt = success_rate(env, most_likely_to_succeed(env, horizon - 1), horizon, episodes)
    learner = ibps.Learner(mdp, seed=seed, **{"horizon": horizon, **settings})
    rng = np.random.default_rng(seed)
    states, best_return, _ = play(env, learner.ask(), horizon, rng.integers(2**31))
    learner.tell(learner.features(states))
    scores, ask_s = [], []
    for _ in range(answers):
        start = time.perf_counter()
        behaviour = learner.ask()
        ask_s.append(time.perf_counter() - start)
        states, ret, _ = play(env, behaviour, horizon, rng.integers(2**31))
        verdict = "better" if ret > best_return else "worse" if ret < best_return else "cant_tell"
        learner.tell(learner.features(states), verdict)
        if verdict == "better":
            best_return = ret
        scores.append(success_rate(env, learner.best_policy(), horizon, episodes) / s_opt)
    solved = next((k + 1 for k, s in enumerate(scores) if s >= 0.9), None)
    return {"task": task, "seed": seed, "dim": mdp.dim, "solved": solved, "scores": scores,
            "ask_s": statistics.median(ask_s), "s_opt": s_opt}


def value(text):
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(text, text)


def compare(args, settings, other):
    """Every task and seed under ``settings`` and under ``settings`` with ``other`` over them:
    the solved counts and the paired mean difference in answers to solve."""
    second = {**settings, **other}
    print(f"settings over the defaults: {settings or 'none'} against {second}; {args.answers} "
          f"answers, {args.seeds} seeds; an unsolved run counts as {args.answers + 1}")
    print("| task | solved, first | solved, second | answers to solve, second minus first: "
          "mean [95% percentile bootstrap] |")
    print("|---|---|---|---|")
    rng = np.random.default_rng(0)
    for task in args.tasks.split(","):
        pairs = []
        for seed in range(args.seeds):
            a, b = (teach(task, seed, args.answers, s, args.episodes)["solved"]
                    for s in (settings, second))
            pairs.append((a, b))
        d = np.array([(b or args.answers + 1) - (a or args.answers + 1) for a, b in pairs], float)
        means = d[rng.integers(len(d), size=(10_000, len(d)))].mean(axis=1)
        lo, hi = np.quantile(means, [0.025, 0.975])
        print(f"| {task} | {sum(a is not None for a, _ in pairs)} of {len(pairs)} | "
              f"{sum(b is not None for _, b in pairs)} of {len(pairs)} | "
              f"{d.mean():+.2f} [{lo:+.2f}, {hi:+.2f}] |", flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tasks", default="frozenlake4,frozenlake8,cliffwalking,taxi")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--answers", type=int, default=30)
    ap.add_argument("--episodes", type=int, default=100, help="episodes that score an answer")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--figure")
    ap.add_argument("--against", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    settings = dict((kv.split("=", 1)[0], value(kv.split("=", 1)[1])) for kv in args.set)
    if args.against:
        compare(args, settings,
                dict((kv.split("=", 1)[0], value(kv.split("=", 1)[1])) for kv in args.against))
        return
    print(f"settings over the defaults: {settings or 'none'}; {args.answers} answers, "
          f"{args.seeds} seeds, answers scored over {args.episodes} episodes")
    print("| task | D | solved within the answers | answers to solve: median (min to max) | "
          "final success / best's: median | best success | ask: median s |")
    print("|---|---|---|---|---|---|---|")
    curves = {}
    for task in args.tasks.split(","):
        runs = [teach(task, s, args.answers, settings, args.episodes) for s in range(args.seeds)]
        done = sorted(r["solved"] for r in runs if r["solved"] is not None)
        spread = (f"{statistics.median(done):g} ({done[0]} to {done[-1]})" if done else "-")
        final = statistics.median(r["scores"][-1] for r in runs)
        ask = statistics.median(r["ask_s"] for r in runs)
        print(f"| {task} | {runs[0]['dim']} | {len(done)} of {len(runs)} | {spread} | "
              f"{final:.2f} | {runs[0]['s_opt']:.2f} | {ask:.3f} |", flush=True)
        curves[task] = [sum(r["solved"] is not None and r["solved"] <= k for r in runs) / len(runs)
                        for k in range(1, args.answers + 1)]
    if args.figure:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 3.5))
        for task, c in curves.items():
            ax.step(range(1, args.answers + 1), c, where="post", label=task)
        ax.set_xlabel("answers (better, worse or can't tell)")
        ax.set_ylabel("share of seeds solved")
        ax.set_ylim(-0.02, 1.02)
        ax.legend()
        ax.set_title("A sparse-reward teacher on gymnasium's tabular tasks")
        fig.tight_layout()
        fig.savefig(args.figure, dpi=120)
        print("wrote", args.figure)


if __name__ == "__main__":
    main()
