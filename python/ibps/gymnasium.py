"""Pools of behaviours from any gymnasium environment: roll out many behaviours, describe each by
a few features, and teach a learner which one you want (``ibps.Learner(pool)``).

Any environment works, continuous states and actions included (classic control, Box2D,
MuJoCo): the learner never needs a model, only each behaviour's feature vector. ::

    import gymnasium as gym
    import numpy as np
    import ibps
    import ibps.gymnasium

    def features(t):   # one row of features per trajectory
        x = t.observations[:, 0]
        return [x.max(), x.min(), np.abs(t.actions).mean(), len(t.actions) / 200]

    pool = ibps.gymnasium.rollouts(gym.make("MountainCarContinuous-v0"), 500, features,
                                   horizon=200, seed=0)
    learner = ibps.Learner(pool, seed=1, particles=2000, thin=20, restarts=20)

Behaviours (``policy=None``): each rollout draws its own random *linear* policy from the
rollout's seed, ``a = clip(W x + b)`` for a box action space (``W``, ``b`` standard normal,
scaled to the action bounds) and ``argmax(W x + b)`` for a discrete one, where ``x`` is the
observation scaled to [-1, 1] by the observation space's bounds where they are finite (a
velocity bounded by 0.07 counts as much as a position bounded by 1.2). The pool then holds
different behaviours rather than the same random walk many times. A callable
``policy(obs) -> action`` is used as it is (a trained agent, a scripted controller), and
``policy(obs, rng) -> action`` also gets the rollout's random generator. ``make_policy(env, rng)
-> policy`` draws a policy of your own family for each rollout (``random_linear_policy`` is the
default one).
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, field
from typing import Any, Callable, Optional, Sequence, Union

import numpy as np

from ._ibps import Pool

__all__ = ["Trajectory", "rollouts", "random_linear_policy"]


@dataclass
class Trajectory:
    """One rollout: ``observations`` (``T + 1`` rows, the first from ``reset``), ``actions``
    (``T`` rows), ``rewards`` (``T``), and whether it ended by termination or truncation
    (``terminated``, ``truncated``; both False when the horizon cut it)."""

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminated: bool = False
    truncated: bool = False
    infos: list = field(default_factory=list)


def _flat(space: Any) -> int:
    shape = getattr(space, "shape", None)
    if shape is None or len(shape) == 0:
        return 1
    return int(np.prod(shape))


def _observation_scale(space: Any, obs_dim: int) -> Callable[[Any], np.ndarray]:
    """The observation as a flat vector, scaled to [-1, 1] along the axes whose bounds are finite."""
    low = np.asarray(getattr(space, "low", np.full(obs_dim, -np.inf)), dtype=np.float64).reshape(-1)
    high = np.asarray(getattr(space, "high", np.full(obs_dim, np.inf)), dtype=np.float64).reshape(-1)
    if low.size != obs_dim:
        low, high = np.full(obs_dim, -np.inf), np.full(obs_dim, np.inf)
    finite = np.isfinite(low) & np.isfinite(high) & (high > low)
    mid, half = np.zeros(obs_dim), np.ones(obs_dim)
    mid[finite] = (low[finite] + high[finite]) / 2
    half[finite] = (high[finite] - low[finite]) / 2

    def scale(obs: Any) -> np.ndarray:
        return (np.asarray(obs, dtype=np.float64).reshape(-1) - mid) / half

    return scale


def random_linear_policy(env: Any, rng: np.random.Generator) -> Callable[[Any], Any]:
    """A random linear policy for ``env``'s spaces, drawn from ``rng`` (see the module's docs)."""
    import gymnasium

    obs_dim = _flat(env.observation_space)
    scale = _observation_scale(env.observation_space, obs_dim)
    space = env.action_space
    if isinstance(space, gymnasium.spaces.Box):
        low = np.where(np.isfinite(space.low), space.low, -1.0).astype(np.float64)
        high = np.where(np.isfinite(space.high), space.high, 1.0).astype(np.float64)
        n = int(np.prod(space.shape))
        w = rng.standard_normal((n, obs_dim))
        b = rng.standard_normal(n)
        mid, half = (low + high).reshape(-1) / 2, (high - low).reshape(-1) / 2

        def box(obs: Any) -> Any:
            z = w @ scale(obs) + b
            a = np.clip(mid + half * z, low.reshape(-1), high.reshape(-1))
            return a.reshape(space.shape).astype(space.dtype)

        return box
    if isinstance(space, gymnasium.spaces.Discrete):
        n = int(space.n)
        w = rng.standard_normal((n, obs_dim))
        b = rng.standard_normal(n)

        def discrete(obs: Any) -> int:
            return int(space.start + np.argmax(w @ scale(obs) + b))

        return discrete
    raise ValueError(
        f"random policies are drawn for Box and Discrete action spaces, not {type(space).__name__}; "
        "give a policy(obs) -> action"
    )


def _takes_rng(policy: Callable[..., Any]) -> bool:
    try:
        params = inspect.signature(policy).parameters.values()
    except (TypeError, ValueError):
        return False
    positional = [p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    return len(positional) >= 2 or any(p.kind == p.VAR_POSITIONAL for p in params)


def rollouts(
    env: Union[Any, str],
    n: int,
    features: Callable[[Trajectory], Sequence[float]],
    horizon: int,
    policy: Optional[Callable[..., Any]] = None,
    seed: int = 0,
    *,
    make_policy: Optional[Callable[[Any, np.random.Generator], Callable[[Any], Any]]] = None,
    feature_names: Optional[Sequence[str]] = None,
    positions: Optional[Callable[[Trajectory], Any]] = None,
    ids: Optional[Sequence[str]] = None,
    with_trajectories: bool = False,
) -> Union[Pool, "tuple[Pool, list[Trajectory]]"]:
    """Rolls out ``n`` behaviours of ``env`` (a gymnasium environment, or an id for
    ``gymnasium.make``) for at most ``horizon`` steps each and returns them as an
    :class:`ibps.Pool` whose candidate ``i`` has the features ``features(trajectory_i)``.

    Rollout ``i`` resets the environment with a seed drawn from ``seed`` and draws its policy
    (``policy=None``: ``make_policy(env, rng)``, by default a random linear policy) and any
    randomness it hands a policy from its own generator, so the same arguments give the same
    pool. ``positions(trajectory)`` (optional) gives each candidate
    2-D positions of shape ``[K, 2]`` to animate as its media; ``feature_names`` names the
    features; ``with_trajectories=True`` also returns the trajectories.

    Errors: ValueError for ``n < 1``, ``horizon < 1``, features that are not one finite row of
    the same length for every trajectory (naming the rollout), or an action space no random
    policy is drawn for.
    """
    import gymnasium

    if isinstance(env, str):
        env = gymnasium.make(env)
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise ValueError(f"n must be a positive number of rollouts, got {n!r}")
    if policy is not None and make_policy is not None:
        raise ValueError("give policy or make_policy, not both")
    if not (isinstance(horizon, (int, np.integer)) and horizon >= 1):
        raise ValueError(f"horizon must be a positive number of steps, got {horizon!r}")
    master = np.random.default_rng(seed)
    seeds = master.integers(0, 2**31 - 1, size=(int(n), 2))
    rows: list[np.ndarray] = []
    paths: list[np.ndarray] = []
    kept: list[Trajectory] = []
    give_rng = policy is not None and _takes_rng(policy)
    for i in range(int(n)):
        rng = np.random.default_rng(int(seeds[i, 1]))
        act = policy if policy is not None else (make_policy or random_linear_policy)(env, rng)
        obs, info = env.reset(seed=int(seeds[i, 0]))
        env.action_space.seed(int(seeds[i, 1]))
        observations, actions, rewards, infos = [np.asarray(obs, dtype=np.float64)], [], [], [info]
        terminated = truncated = False
        for _ in range(int(horizon)):
            a = act(obs, rng) if give_rng else act(obs)
            obs, reward, terminated, truncated, info = env.step(a)
            observations.append(np.asarray(obs, dtype=np.float64))
            actions.append(np.asarray(a, dtype=np.float64))
            rewards.append(float(reward))
            infos.append(info)
            if terminated or truncated:
                break
        t = Trajectory(
            observations=np.stack(observations),
            actions=np.stack(actions),
            rewards=np.asarray(rewards, dtype=np.float64),
            terminated=bool(terminated),
            truncated=bool(truncated),
            infos=infos,
        )
        row = np.asarray(features(t), dtype=np.float64).reshape(-1)
        if rows and row.shape != rows[0].shape:
            raise ValueError(
                f"features of rollout {i} have {row.size} numbers, those of rollout 0 {rows[0].size}"
            )
        if not np.all(np.isfinite(row)):
            raise ValueError(f"features of rollout {i} are not all finite: {row.tolist()}")
        rows.append(row)
        if positions is not None:
            p = np.asarray(positions(t), dtype=np.float64)
            if p.ndim != 2 or p.shape[1] != 2:
                raise ValueError(f"positions of rollout {i} must have shape [K, 2], got {p.shape}")
            paths.append(p)
        if with_trajectories:
            kept.append(t)
    pool = Pool(
        np.stack(rows),
        ids=list(ids) if ids is not None else None,
        media=paths if positions is not None else None,
        feature_names=list(feature_names) if feature_names is not None else None,
    )
    return (pool, kept) if with_trajectories else pool
