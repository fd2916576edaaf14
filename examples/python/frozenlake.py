"""Learn FrozenLake (gymnasium) from a simulated teacher's preferences, and plot the learning curve.

The learner plans in FrozenLake's own model (``ibps.Mdp.from_gymnasium``); every demonstration is
played in the gymnasium environment itself, and a simulated teacher, who likes the robot near the
goal and dislikes holes and errs now and then (logistic noise), says whether it was better or worse
than the best one so far. At the end the answer is played in gymnasium: how often it reaches the
goal. Run from the repository's root after ``pip install ./python gymnasium matplotlib``:

    python examples/python/frozenlake.py            # writes frozenlake.png
"""

import sys

import gymnasium as gym
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import ibps

INTERACTIONS, HORIZON, GAMMA, SEED = 60, 100, 0.95, 0
out = sys.argv[1] if len(sys.argv) > 1 else "frozenlake.png"

env = gym.make("FrozenLake-v1", map_name="4x4", is_slippery=True)
mdp = ibps.Mdp.from_gymnasium(env)
goal = mdp.state_names.index("(3, 3) G")
# The teacher's utility: near the goal is good (2^-distance), a hole is bad.
w_star = np.array([-1.0 if name.endswith("H") else 2.0 ** -(abs(3 - s // 4) + abs(3 - s % 4))
                   for s, name in enumerate(mdp.state_names)])
w_star /= np.linalg.norm(w_star)

# The paper's settings, renewed by resample-move, as when the result below was documented.
learner = ibps.Learner(mdp, seed=SEED, preset="paper", rejuvenation="resample-move",
                       particles=3000, thin=50, restarts=20, horizon=HORIZON,
                       gamma=GAMMA, agent_noise="ridge-integrated:0.5")
teacher_rng = np.random.default_rng(SEED)


def demonstrate(behaviour, episode_seed):
    """Plays a behaviour in gymnasium for HORIZON steps; after a hole or the goal the robot stays."""
    state, _ = env.reset(seed=episode_seed)
    states = [state]
    rng = np.random.default_rng(episode_seed)
    while len(states) < HORIZON:
        action = rng.integers(mdp.num_actions) if isinstance(behaviour, str) else behaviour[state]
        state, _, terminated, truncated, _ = env.step(int(action))
        states.append(state)
        if terminated or truncated:
            states += [state] * (HORIZON - len(states))  # terminal states are absorbing
    return np.array(states)


def teacher(u, u_best):
    """Can't tell when both are worth the same; otherwise better or worse, with logistic noise of
    temperature 0.02 on the utility difference."""
    z = (u - u_best) @ w_star
    if abs(z) < 1e-9:
        return "cant_tell"
    return "better" if teacher_rng.random() < 1.0 / (1.0 + np.exp(-z / 0.02)) else "worse"


def success_rate(policy, episodes=200):
    wins = 0
    for e in range(episodes):
        states = demonstrate(policy, 10_000 + e)
        wins += states[-1] == goal
    return wins / episodes


optimum = mdp.expected_features(mdp.optimal_policy(w_star, GAMMA, HORIZON), GAMMA, HORIZON) @ w_star
# The uniformly random policy's utility (a mean over 500 sampled runs): the curve reads
# (u - random) / (optimum - random), 0 for random actions and 1 for the optimum, whatever the
# utilities' sign.
u_random = np.mean([learner.features(mdp.sample("random", HORIZON, seed=s)) @ w_star
                  for s in range(500)])
learner.tell(learner.features(demonstrate(learner.ask(), 0)))
curve, errors = [], 0
for t in range(1, INTERACTIONS + 1):
    u = learner.features(demonstrate(learner.ask(), t))
    verdict = teacher(u, learner.u_best)
    errors += verdict != "cant_tell" and (verdict == "better") != ((u - learner.u_best) @ w_star > 0)
    learner.tell(u, verdict)
    answer = learner.expected_features(learner.best_policy()) @ w_star
    curve.append((answer - u_random) / (optimum - u_random))

policy = learner.best_policy()
print(f"after {INTERACTIONS} verdicts ({learner.n_judgments} preferences, {errors} of them mistaken): "
      f"{100 * curve[-1]:.1f}% of the way from random actions' utility to the optimum; the answer reaches the goal in "
      f"{100 * success_rate(policy):.0f}% of 200 episodes (the optimal policy: "
      f"{100 * success_rate(mdp.optimal_policy(w_star, GAMMA, HORIZON)):.0f}%, "
      f"random actions: {100 * success_rate('random'):.0f}%)")
print("answer:", " ".join(mdp.action_names[a] for a in policy))

fig, ax = plt.subplots(figsize=(6, 3.5))
ax.plot(range(1, INTERACTIONS + 1), curve, marker="o", markersize=3)
ax.axhline(1.0, color="grey", linestyle="--", linewidth=1)
ax.set_xlabel("verdicts (better, worse or can't tell)")
ax.set_ylabel("(answer - random) / (optimum - random)")
ax.set_title("IBPS learns FrozenLake 4x4 (slippery) from preferences")
ax.set_ylim(min(0.0, min(curve)) - 0.05, 1.05)
fig.tight_layout()
fig.savefig(out, dpi=120)
print("wrote", out)
