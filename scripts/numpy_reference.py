#!/usr/bin/env python3
"""A numpy implementation of one IBPS session in the paper's grid world, to time ibps against.

This is the session `ibps run --preset paper` runs (docs/algorithm.md sections 1 to 6), written
with numpy alone, so that its CPU time can be compared with the Rust engine's:

* the 5 x 5 grid world of `GridWorld::paper` (start in the centre cell 12, goal the upper-right
  cell 4, actions up/down/left/right/stay, a move succeeds with probability 1/2 and otherwise
  leaves the robot in place), one-hot features, horizon H = 300, gamma = 0.95, trajectory
  features `u = sum_{h<H} gamma^h phi(s_h) / Z_H` (the L1 normalisation);
* a simulated expert with the true utility `w*(s) ~ 2^-d(s)` (the utility `ibps run` and the
  paper sweep use; `--utility random` draws one uniformly on the sphere instead) and the
  ridge-integrated noise model with M_E = 1/4;
* a learner with n = 10,000 particles uniform on the sphere, the agent's ridge-integrated noise
  M_A = 1/4, the importance update, and a rejuvenation whenever ESS < n / 5;
* the rejuvenation is the paper's random-walk Metropolis chain (a radius d ~ U[0.4, 3], a point
  uniform in the ball B(w, d) projected on the sphere, accepted with min(1, p(w') / p(w)) on the
  full posterior), vectorised: n chains run side by side, all started from the particle of
  highest weight, each for `thin` = 500 steps, and the n final states are the new particles.
  That is the same number of Metropolis steps as the paper's single chain of thin * n steps kept
  every thin-th step (which cannot be vectorised: each step depends on the one before), and
  every chain has a burn-in of `thin` steps instead of the single chain's correlated states;
* the selection is query iteration (EUS_NL) with R = 50 restarts, at most K_max = 20 Policy
  Iteration solves per restart, the candidates scored by EUS_NL averaged over m = 10 trajectories
  sampled from them, with the caches ibps uses (a solve per distinct reward vector, an evaluation
  per distinct policy, a successor per policy); Policy Iteration evaluates exactly with one dense
  solve and improves greedily over all states at once, ties to the lowest action;
* 60 interactions; the answer after each is Policy Iteration for the posterior mean.

Only numpy is used (no numba, no jax). Run it on one core with the BLAS threads pinned:

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 \\
        taskset -c 1 python3 scripts/numpy_reference.py --sessions 2 --seed 1

It prints, per session, the true utility of the answer (Policy Iteration for the posterior mean)
after the last interaction as a fraction of the optimal one, the expert's errors, the
rejuvenations and the selections with their CPU time, then the total wall and CPU times.
`scripts/numpy-vs-ibps.sh` times it against `ibps run` (BENCHMARKS.md).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

ROWS = COLS = 5
N_STATES = ROWS * COLS
N_ACTIONS = 5
START = 2 * COLS + 2
GOAL = (0, 4)
SUCCESS = 0.5


def grid_world() -> np.ndarray:
    """The transition tensor P[s, a, s'] of the paper's 5 x 5 grid world."""
    p = np.zeros((N_STATES, N_ACTIONS, N_STATES))
    for row in range(ROWS):
        for col in range(COLS):
            s = row * COLS + col
            targets = [
                (row - 1, col) if row > 0 else None,
                (row + 1, col) if row + 1 < ROWS else None,
                (row, col - 1) if col > 0 else None,
                (row, col + 1) if col + 1 < COLS else None,
            ]
            for a, t in enumerate(targets):
                if t is None:
                    p[s, a, s] = 1.0
                else:
                    p[s, a, t[0] * COLS + t[1]] += SUCCESS
                    p[s, a, s] += 1.0 - SUCCESS
            p[s, 4, s] = 1.0
    return p


def distance_utility() -> np.ndarray:
    """The true utility `w*(s) ~ 2^-d(s)`, d the Manhattan distance to the goal, unit norm."""
    s = np.arange(N_STATES)
    d = np.abs(s // COLS - GOAL[0]) + np.abs(s % COLS - GOAL[1])
    w = 0.5 ** d
    return w / np.linalg.norm(w)


def uniform_sphere(rng: np.random.Generator, n: int, dim: int) -> np.ndarray:
    """n points uniform on the unit sphere of R^dim (normalised standard Gaussians)."""
    x = rng.standard_normal((n, dim))
    return x / np.linalg.norm(x, axis=1, keepdims=True)


def _f(z: np.ndarray, m: float) -> np.ndarray:
    """f(x) = 1 - x + x ln x at x = min(|z| / m, 1); f(0) = 1, f(1) = 0.

    Near x = 1, where f vanishes like (1 - x)^2 / 2, f is summed as its series in y = 1 - x,
    `sum_{k>=2} y^k / (k (k - 1))`, so f stays accurate in relative terms there.
    """
    x = np.abs(z)
    x *= 1.0 / m
    np.clip(x, 1e-300, 1.0, out=x)
    f = np.log(x)
    f *= x
    f += 1.0
    f -= x
    near = x > 0.99
    if near.any():
        y = 1.0 - x[near]
        f[near] = y * y * (1 / 2 + y * (1 / 6 + y * (1 / 12 + y * (1 / 20 + y / 30))))
    return f


def ridge_integrated_p(z: np.ndarray, m: float) -> np.ndarray:
    """P(z) of the ridge-integrated model (eq. 1) with parameter m, elementwise.

    P(z) = 1/2 + z/(2m) (1 + ln(m/|z|)) for |z| < m, 1 above, 0 below -m: with x = |z|/m and
    f(x) = 1 - x + x ln x, P is 1 - f/2 for z > 0 and f/2 for z <= 0 (f(0) = 1 gives 1/2).
    """
    half = 0.5 * _f(z, m)
    return np.where(z > 0.0, 1.0 - half, half)


def ridge_integrated_log_p(z: np.ndarray, m: float) -> np.ndarray:
    """ln P(z) of the ridge-integrated model, elementwise (-inf where P = 0)."""
    with np.errstate(divide="ignore"):
        return np.log(ridge_integrated_p(z, m))


class World:
    """The tabular model: Policy Iteration, expected features and trajectory sampling."""

    def __init__(self, horizon: int, gamma: float):
        self.p = grid_world()
        self.cum = np.cumsum(self.p, axis=2)
        self.horizon = horizon
        self.gamma = gamma
        self.discounts = gamma ** np.arange(horizon)
        self.z_h = self.discounts.sum()
        self.mu0 = np.zeros(N_STATES)
        self.mu0[START] = 1.0
        self.states = np.arange(N_STATES)

    def policy_iteration(self, reward: np.ndarray, start: np.ndarray | None = None) -> np.ndarray:
        """The optimal deterministic policy for the state reward r (V = r + gamma P_pi V).

        Evaluation is one dense solve; improvement is greedy in gamma P(.|s, a) V over all
        states at once, ties (within a relative 1e-12) to the lowest action; it stops when the
        policy repeats.
        """
        pi = np.zeros(N_STATES, dtype=np.intp) if start is None else start.copy()
        eye = np.eye(N_STATES)
        for _ in range(1000):
            p_pi = self.p[self.states, pi]
            v = np.linalg.solve(eye - self.gamma * p_pi, reward)
            q = self.p @ v  # (S, A): P(.|s, a) V
            best = q.max(axis=1, keepdims=True)
            ok = q >= best - 1e-12 * np.abs(best)
            new = np.argmax(ok, axis=1)
            if np.array_equal(new, pi):
                break
            pi = new
        return pi

    def expected_features(self, pi: np.ndarray) -> np.ndarray:
        """u_bar(pi) = mu0 sum_{h<H} (gamma P_pi)^h / Z_H, in closed form."""
        g = self.gamma * self.p[self.states, pi]
        eye = np.eye(N_STATES)
        total = (eye - np.linalg.matrix_power(g, self.horizon)) @ np.linalg.inv(eye - g)
        return (self.mu0 @ total) / self.z_h

    def sample(self, pis: np.ndarray | None, count: int, rng: np.random.Generator) -> np.ndarray:
        """Trajectory features of `count` trajectories of H states from the start state.

        `pis` is a (count, S) array of policies, or None for the uniformly random stochastic
        behaviour (a fresh uniform action at every step, the paper's first demonstration).
        """
        s = np.full(count, START, dtype=np.intp)
        visited = np.empty((count, self.horizon), dtype=np.intp)
        rows = np.arange(count)
        for h in range(self.horizon):
            visited[:, h] = s
            if pis is None:
                a = rng.integers(0, N_ACTIONS, size=count)
            else:
                a = pis[rows, s]
            u = rng.random(count)
            s = np.minimum((self.cum[s, a] <= u[:, None]).sum(axis=1), N_STATES - 1)
        flat = (rows[:, None] * N_STATES + visited).ravel()
        weights = np.broadcast_to(self.discounts, visited.shape).ravel()
        feats = np.bincount(flat, weights=weights, minlength=count * N_STATES)
        return feats.reshape(count, N_STATES) / self.z_h


class Posterior:
    """Importance-weighted particles on the sphere with the paper's Metropolis rejuvenation."""

    def __init__(self, args: argparse.Namespace, rng: np.random.Generator):
        self.args = args
        self.rng = rng
        self.w = uniform_sphere(rng, args.particles, N_STATES)
        self.logw = np.zeros(args.particles)
        self.diffs: list[np.ndarray] = []
        self.rejuvenations = 0
        self.rejuvenate_cpu = 0.0

    def weights(self) -> np.ndarray:
        """Normalised weights omega_i."""
        e = np.exp(self.logw - self.logw.max())
        return e / e.sum()

    def ess(self) -> float:
        """Effective sample size 1 / sum omega_i^2."""
        om = self.weights()
        return 1.0 / float(om @ om)

    def log_likelihood(self, w: np.ndarray, diffs: np.ndarray) -> np.ndarray:
        """ln p(w; U_t) of each row of w: the sum over every judgment of ln P_A(<w, d_j>).

        The factors are multiplied in probability space (one logarithm per row, as ibps does);
        rows whose product underflows without a zero factor are summed in log space instead.
        """
        p = ridge_integrated_p(w @ diffs.T, self.args.agent_noise)
        prod = p.prod(axis=1)
        with np.errstate(divide="ignore"):
            ll = np.log(prod)
            under = (prod == 0.0) & (p > 0.0).all(axis=1)
            if under.any():
                ll[under] = np.log(p[under]).sum(axis=1)
        return ll

    def update(self, winner: np.ndarray, loser: np.ndarray) -> bool:
        """The importance update for one judgment, then a rejuvenation if ESS < n / r."""
        d = winner - loser
        self.diffs.append(d)
        self.logw += ridge_integrated_log_p(self.w @ d, self.args.agent_noise)
        if not np.isfinite(self.logw.max()):
            raise RuntimeError(
                f"posterior update: every particle contradicts one of the {len(self.diffs)} "
                "judgments (the degenerate recovery is not implemented here)"
            )
        if self.ess() < self.args.particles / self.args.ess_ratio:
            self.rejuvenate()
            return True
        return False

    def rejuvenate(self) -> None:
        """n Metropolis chains side by side, each `thin` steps from the best particle.

        Proposal: a radius d ~ U[d_min, d_max], a point uniform in the ball B(w, d) (a Gaussian
        direction scaled by d U^(1/D)), projected on the sphere; accepted with
        min(1, p(w') / p(w)) on the full posterior. The final states become the particles, with
        uniform weights.
        """
        cpu0 = time.process_time()
        a, rng = self.args, self.rng
        n, dim = a.particles, N_STATES
        diffs = np.array(self.diffs)
        start = self.w[np.flatnonzero(self.logw == self.logw.max())[-1]]
        w = np.tile(start, (n, 1))
        ll = np.full(n, self.log_likelihood(start[None, :], diffs)[0])
        for _ in range(a.thin):
            log_u = np.log(rng.random(n))
            radius = rng.uniform(a.d_min, a.d_max, n) * rng.random(n) ** (1.0 / dim)
            prop = rng.standard_normal((n, dim))
            prop *= (radius / np.sqrt(np.einsum("ij,ij->i", prop, prop)))[:, None]
            prop += w
            norm = np.sqrt(np.einsum("ij,ij->i", prop, prop))
            ok = norm > 0.0  # a proposal of norm 0 is rejected
            prop /= np.where(ok, norm, 1.0)[:, None]
            ll_prop = self.log_likelihood(prop, diffs)
            accept = ok & (log_u < ll_prop - ll)
            w[accept] = prop[accept]
            ll[accept] = ll_prop[accept]
        self.w = w
        self.logw = np.zeros(n)
        self.rejuvenations += 1
        self.rejuvenate_cpu += time.process_time() - cpu0

    def sample_index(self) -> int:
        """One particle index drawn by weight."""
        return int(self.rng.choice(self.args.particles, p=self.weights()))

    def mean(self) -> np.ndarray:
        """The posterior mean w_bar = sum omega_i w_i."""
        return self.weights() @ self.w


class Selection:
    """Query iteration (docs/algorithm.md section 5) for one (posterior, u_best) pair."""

    def __init__(self, world: World, post: Posterior, u_best: np.ndarray, args: argparse.Namespace):
        self.world, self.args = world, args
        om = post.weights()
        live = om > 0.0
        self.om = om[live]
        self.w = post.w[live]
        self.best_util = self.w @ u_best
        self.nodes: dict[bytes, tuple[np.ndarray, np.ndarray, float, np.ndarray]] = {}
        self.successors: dict[bytes, bytes | None] = {}
        self.answers: dict[bytes, bytes] = {}
        self.solved_dirs: list[np.ndarray] = []
        self.solved_pis: list[np.ndarray] = []
        self.solves = 0

    def eus_nl(self, utilities: np.ndarray) -> float:
        """EUS_NL = sum omega_i max(<w_i, u>, <w_i, u_best>) from the utilities <w_i, u>."""
        return float(self.om @ np.maximum(utilities, self.best_util))

    def solve(self, w: np.ndarray, fallback: np.ndarray | None) -> bytes:
        """Policy Iteration for <w, phi>, warm-started from the closest direction solved."""
        key = w.tobytes()
        if key in self.answers:
            return self.answers[key]
        self.solves += 1
        unit = w / np.linalg.norm(w)
        init = fallback
        if self.solved_dirs:
            init = self.solved_pis[int(np.argmax(np.array(self.solved_dirs) @ unit))]
        pi = self.world.policy_iteration(w, init)
        self.solved_dirs.append(unit)
        self.solved_pis.append(pi)
        self.answers[key] = pi.tobytes()
        self.node(pi)
        return pi.tobytes()

    def node(self, pi: np.ndarray) -> None:
        """Evaluates a policy once: u_bar, the particles' utilities, EUS_NL."""
        key = pi.tobytes()
        if key not in self.nodes:
            u_bar = self.world.expected_features(pi)
            util = self.w @ u_bar
            self.nodes[key] = (pi, u_bar, self.eus_nl(util), util)

    def successor(self, key: bytes) -> bytes | None:
        """pi_{k+1} from pi_k, or None when w_{k+1} = 0."""
        if key not in self.successors:
            pi, _, _, util = self.nodes[key]
            w_next = (self.om * (util > self.best_util)) @ self.w
            self.successors[key] = None if not w_next.any() else self.solve(w_next, pi)
        return self.successors[key]

    def iterate(self, w0: np.ndarray) -> bytes:
        """One restart: the last policy whose EUS_NL strictly increased."""
        key = self.solve(w0, None)
        eus = self.nodes[key][2]
        for _ in range(1, self.args.k_max):
            nxt = self.successor(key)
            if nxt is None:
                break
            if nxt == key or np.array_equal(self.nodes[nxt][1], self.nodes[key][1]):
                break
            if self.nodes[nxt][2] <= eus:
                break
            key, eus = nxt, self.nodes[nxt][2]
        return key

    def choose(self, post: Posterior, rng: np.random.Generator) -> np.ndarray:
        """R restarts; candidates (distinct u_bar) scored by EUS_NL over m sampled trajectories."""
        candidates: list[bytes] = []
        for _ in range(self.args.restarts):
            w0 = post.w[post.sample_index()]
            key = self.iterate(w0)
            u_bar = self.nodes[key][1]
            if not any(np.array_equal(self.nodes[c][1], u_bar) for c in candidates):
                candidates.append(key)
        m = self.args.samples
        if m == 0:
            scores = np.array([self.nodes[c][2] for c in candidates])
        else:
            pis = np.repeat(np.array([self.nodes[c][0] for c in candidates]), m, axis=0)
            feats = self.world.sample(pis, len(pis), rng)
            util = feats @ self.w.T  # (C m, n)
            eus = np.maximum(util, self.best_util) @ self.om
            scores = eus.reshape(len(candidates), m).mean(axis=1)
        return self.nodes[candidates[int(np.argmax(scores))]][0]


def session(args: argparse.Namespace, rng: np.random.Generator) -> dict:
    """One simulated session of `args.interactions` judgments; returns its summary."""
    world = World(args.horizon, args.gamma)
    if args.utility == "random":
        w_star = uniform_sphere(rng, 1, N_STATES)[0]
    else:
        w_star = distance_utility()
    post = Posterior(args, rng)
    u_best = world.sample(None, 1, rng)[0]
    errors = 0
    select_cpu = 0.0
    for _ in range(args.interactions):
        t0 = time.process_time()
        pi = Selection(world, post, u_best, args).choose(post, rng)
        select_cpu += time.process_time() - t0
        u = world.sample(pi[None, :], 1, rng)[0]
        z = float(w_star @ (u - u_best))
        better = rng.random() < float(ridge_integrated_p(np.array([z]), args.expert_noise)[0])
        errors += (better and z < 0) or (not better and z > 0)
        if better:
            post.update(u, u_best)
            u_best = u
        else:
            post.update(u_best, u)
    answer = world.policy_iteration(post.mean())
    optimal = world.policy_iteration(w_star)
    true_u = float(w_star @ world.expected_features(answer))
    best_u = float(w_star @ world.expected_features(optimal))
    return {
        "true_utility": true_u,
        "optimal_true_utility": best_u,
        "fraction": true_u / best_u,
        "rejuvenations": post.rejuvenations,
        "expert_errors": int(errors),
        "select_cpu": select_cpu,
        "rejuvenate_cpu": post.rejuvenate_cpu,
    }


def parse(argv: list[str]) -> argparse.Namespace:
    """The command line; every default is the paper's setting (`ibps run --preset paper`)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sessions", type=int, default=2, help="sessions to run (default 2)")
    p.add_argument("--seed", type=int, default=1, help="seed of the numpy Generator (default 1)")
    p.add_argument("--interactions", type=int, default=60)
    p.add_argument("--particles", type=int, default=10_000)
    p.add_argument("--ess-ratio", type=float, default=5.0)
    p.add_argument("--thin", type=int, default=500)
    p.add_argument("--d-min", type=float, default=0.4)
    p.add_argument("--d-max", type=float, default=3.0)
    p.add_argument("--restarts", type=int, default=50)
    p.add_argument("--k-max", type=int, default=20)
    p.add_argument("--samples", type=int, default=10)
    p.add_argument("--horizon", type=int, default=300)
    p.add_argument("--gamma", type=float, default=0.95)
    p.add_argument("--agent-noise", type=float, default=0.25, help="M_A (default 1/4)")
    p.add_argument("--expert-noise", type=float, default=0.25, help="M_E (default 1/4)")
    p.add_argument(
        "--utility",
        choices=["distance", "random"],
        default="distance",
        help="the expert's true utility: 2^-d to the goal (as ibps run) or uniform on the sphere",
    )
    a = p.parse_args(argv)
    checks = [
        (a.sessions >= 1, "--sessions must be at least 1"),
        (a.interactions >= 1, "--interactions must be at least 1"),
        (a.particles >= 1, "--particles must be at least 1"),
        (a.ess_ratio > 1.0, "--ess-ratio must exceed 1"),
        (a.thin >= 1, "--thin must be at least 1"),
        (0.0 < a.d_min <= a.d_max, "need 0 < --d-min <= --d-max"),
        (a.restarts >= 1 and a.k_max >= 1, "--restarts and --k-max must be at least 1"),
        (a.samples >= 0, "--samples must be non-negative"),
        (a.horizon >= 1, "--horizon must be at least 1"),
        (0.0 < a.gamma < 1.0, "--gamma must lie in (0, 1)"),
        (a.agent_noise > 0.0 and a.expert_noise > 0.0, "noise parameters must be positive"),
    ]
    for ok, message in checks:
        if not ok:
            p.error(message)
    return a


def main(argv: list[str]) -> int:
    """Runs the sessions and prints their outcome and the times."""
    args = parse(argv)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    streams = np.random.SeedSequence(args.seed).spawn(args.sessions)
    for k, ss in enumerate(streams):
        r = session(args, np.random.Generator(np.random.PCG64(ss)))
        print(
            f"session {k}: true utility {r['true_utility']:.4f} of optimal "
            f"{r['optimal_true_utility']:.4f} ({100 * r['fraction']:.1f}%) after "
            f"{args.interactions} interactions; {r['expert_errors']} expert errors; "
            f"{r['rejuvenations']} rejuvenations ({r['rejuvenate_cpu']:.1f} CPU-s); "
            f"{args.interactions} selections ({r['select_cpu']:.1f} CPU-s)"
        )
        sys.stdout.flush()
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    print(f"total: {wall:.2f} s wall, {cpu:.2f} s CPU for {args.sessions} session(s)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
