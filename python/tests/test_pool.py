"""Pools: ibps.Pool, ibps.Learner over a pool, ibps.run(pool=...), ibps.gymnasium.rollouts."""

import copy
import json
import pickle
import subprocess

import gymnasium as gym
import numpy as np
import pytest

import ibps
import ibps.gymnasium

SMALL = dict(particles=300, thin=5, restarts=6)


def random_pool(n=200, d=3, seed=0):
    return np.random.default_rng(seed).uniform(-1, 1, size=(n, d))


def teach(learner, features, w, judgments):
    """A noiseless teacher who prefers higher <w, u>."""
    first = learner.ask()
    learner.tell(first)
    for _ in range(judgments):
        i = learner.ask()
        better = features[i] @ w > learner.u_best @ w
        learner.tell(i, "better" if better else "worse")


def test_a_pool_holds_its_candidates_and_refuses_bad_arrays():
    f = random_pool(10, 3)
    pool = ibps.Pool(f, ids=[f"c{i}" for i in range(10)], feature_names=["a", "b", "c"])
    assert len(pool) == 10 and pool.dim == 3
    assert np.array_equal(pool.features, f)
    assert pool.ids[3] == "c3" and pool.feature_names == ["a", "b", "c"]
    assert np.array_equal(pool.row(4), f[4])
    bad = f.copy()
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"features\[2, 1\].*nan"):
        ibps.Pool(bad)
    with pytest.raises(ValueError, match="shape"):
        ibps.Pool(f[0])
    with pytest.raises(ValueError, match="too large"):
        ibps.Pool([[1.0, 1e200]])
    with pytest.raises(ValueError, match="N = 0"):
        ibps.Pool(np.zeros((0, 3)))
    with pytest.raises(ValueError, match="already"):
        ibps.Pool(f[:2], ids=["x", "x"])
    with pytest.raises(ibps.InvalidInputError):
        ibps.Pool(f[:2], media=["a.gif"])


def test_pools_save_load_pickle_and_copy(tmp_path):
    f = random_pool(20, 4)
    media = [f"clip{i}.mp4" for i in range(19)] + [np.array([[0.0, 1.0], [2.0, 3.0]])]
    pool = ibps.Pool(f, media=media)
    for name in ["p.npy", "p.json"]:
        pool.save(tmp_path / name)
        again = ibps.Pool.load(tmp_path / name)
        assert np.array_equal(again.features, f), name
    assert ibps.Pool.load(tmp_path / "p.json").media[0] == "clip0.mp4"
    assert np.array_equal(ibps.Pool.load(tmp_path / "p.json").media[19], media[19])
    np.save(tmp_path / "n.npy", f.astype(np.float32))
    assert ibps.Pool.load(tmp_path / "n.npy").features.shape == (20, 4)
    assert np.array_equal(pickle.loads(pickle.dumps(pool)).features, f)
    c = copy.deepcopy(pool)
    c.append(np.ones((1, 4)), media=["x.gif"])
    assert len(c) == 21 and len(pool) == 20
    (tmp_path / "bad.json").write_text('{"format": "ibps-pool/1", "features": [[1, 2], [3]]}')
    with pytest.raises(ValueError, match=r"bad.json.*features\[1\]"):
        ibps.Pool.load(tmp_path / "bad.json")
    with pytest.raises(FileNotFoundError):
        ibps.Pool.load(tmp_path / "missing.npy")


def test_a_learner_over_a_pool_learns_what_the_teacher_wants():
    f = random_pool(500, 3, seed=1)
    w = np.array([0.8, -0.2, 0.5])
    values = f @ w
    learner = ibps.Learner(ibps.Pool(f), seed=3, **SMALL)
    assert learner.mdp is None and len(learner.pool) == 500
    first = learner.ask()
    assert isinstance(first, int) and 0 <= first < 500
    assert learner.ask() == first  # asking changes nothing
    teach(learner, f, w, 20)
    assert learner.n_demonstrations == 21 and learner.n_judgments == 20
    best = learner.best()
    assert isinstance(best, int)
    normalised = (values[best] - values.mean()) / (values.max() - values.mean())
    assert normalised > 0.9, normalised
    with pytest.raises(TypeError, match="pool"):
        learner.best_policy()
    with pytest.raises(ValueError, match="not a candidate"):
        learner.tell(500, "better")
    with pytest.raises(ValueError, match="not a candidate"):
        learner.tell(-1, "better")


def test_history_replay_pickle_undo_and_settings_round_trip():
    f = random_pool(300, 3, seed=2)
    pool = ibps.Pool(f)
    learner = ibps.Learner(pool, seed=5, **SMALL)
    teach(learner, f, np.array([1.0, 0.5, -0.5]), 6)
    learner.tell([0.1, 0.2, 0.3], "worse")  # a behaviour outside the pool
    h = learner.history()
    assert len(h) == 8 and h[7]["candidate"] is None and h[1]["candidate"] is not None
    again = ibps.Learner.replay(pool, h, seed=learner.seed, **learner.settings)
    for other in [again, pickle.loads(pickle.dumps(learner)), copy.deepcopy(learner)]:
        assert other.ask() == learner.ask()
        assert other.best() == learner.best()
        assert np.array_equal(other.posterior_mean(), learner.posterior_mean())
    fresh = ibps.Learner(pool, seed=learner.seed, **learner.settings)
    assert fresh.n_demonstrations == 0
    before = ibps.Learner.replay(pool, h[:-1], seed=learner.seed, **learner.settings)
    learner.undo()
    assert np.array_equal(learner.posterior_mean(), before.posterior_mean())
    assert learner.ask() == before.ask()


def test_appended_candidates_reach_the_learner():
    f = random_pool(100, 2, seed=4)
    pool = ibps.Pool(f)
    learner = ibps.Learner(pool, seed=1, strategy="eu-optimal", **SMALL)
    learner.tell(learner.ask())
    far = 1e3 * learner.posterior_mean()
    assert pool.append(far[None, :]) == 100
    assert learner.best() == 100 and learner.ask() == 100
    with pytest.raises(ValueError, match="columns"):
        pool.append(np.ones((1, 3)))


def test_run_over_a_pool_matches_the_command(ibps_bin, tmp_path):
    f = random_pool(150, 3, seed=6)
    pool = ibps.Pool(f)
    pool.save(tmp_path / "p.npy")
    w = [0.3, 0.9, -0.2]
    (tmp_path / "w.json").write_text(json.dumps({"format": "ibps-utility/1", "weights": w}))
    opts = dict(runs=2, interactions=4, seed=9, **SMALL)
    rows = ibps.run(pool=pool, utility=w, timing=False, **opts)
    assert len(rows) == 8
    out = tmp_path / "cli.jsonl"
    flags = [x for k, v in opts.items() for x in (f"--{k}", str(v))]
    subprocess.run(
        [ibps_bin, "run", "--pool", str(tmp_path / "p.npy"), "--utility", str(tmp_path / "w.json"),
         *flags, "--no-timing", "--quiet", "--out", str(out)],
        check=True, capture_output=True, text=True,
    )
    cli = [json.loads(x) for x in out.read_text().splitlines()[1:]]
    for a, b in zip(rows, cli):
        a.pop("setting"), b.pop("setting")
        b.setdefault("shown", b["interaction"] + 1)  # files leave it out when it is that
        assert a == b
    with pytest.raises(ValueError, match="utility"):
        ibps.run(pool=pool)


def test_rollouts_of_a_continuous_gymnasium_task_are_reproducible():
    def features(t):
        return [t.observations[:, 0].max(), float(np.abs(t.actions).mean()), len(t.actions) / 30]

    def positions(t):
        return t.observations[:, :2]

    env = gym.make("MountainCarContinuous-v0")
    a = ibps.gymnasium.rollouts(env, 6, features, horizon=30, seed=3, positions=positions)
    b = ibps.gymnasium.rollouts("MountainCarContinuous-v0", 6, features, horizon=30, seed=3)
    assert len(a) == 6 and a.dim == 3
    assert np.array_equal(a.features, b.features)
    assert len({tuple(r) for r in a.features.tolist()}) == 6  # six different behaviours
    assert a.media[0].shape[1] == 2
    # a given policy, with and without the rollout's generator
    still = ibps.gymnasium.rollouts(env, 2, features, horizon=10, policy=lambda obs: np.zeros(1))
    assert np.all(still.features[:, 1] == 0.0)
    noisy = ibps.gymnasium.rollouts(
        env, 2, features, horizon=10, policy=lambda obs, rng: rng.uniform(-1, 1, size=1), seed=1
    )
    assert np.all(noisy.features[:, 1] > 0.0)
    pool, trajectories = ibps.gymnasium.rollouts(
        gym.make("CartPole-v1"), 3, lambda t: [len(t.actions)], horizon=50, with_trajectories=True
    )
    assert [len(t.actions) for t in trajectories] == pool.features[:, 0].astype(int).tolist()
    rows = iter([[1.0], [1.0, 2.0], [1.0]])
    with pytest.raises(ValueError, match="rollout 1"):
        ibps.gymnasium.rollouts(env, 3, lambda t: next(rows), horizon=4)
    with pytest.raises(ValueError, match="n must be"):
        ibps.gymnasium.rollouts(env, 0, features, horizon=5)


def test_few_particles_for_many_features_warn_as_the_command_line_does():
    import warnings

    rng = np.random.default_rng(0)
    wide = ibps.Pool(rng.normal(size=(50, 100)))
    with pytest.warns(UserWarning, match="D = 100 utility dimensions is large for 300 particles"):
        ibps.Learner(wide, particles=300)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ibps.Learner(ibps.Pool(rng.normal(size=(50, 4))), particles=300)


def test_a_short_discount_given_explicitly_warns_and_a_restore_does_not():
    import pickle
    import warnings

    mdp = ibps.Mdp.gridworld()
    small = dict(particles=50, restarts=1, samples=1)
    with pytest.warns(UserWarning, match=r"gamma = 0.95 weighs step 150 of a 300-step demonstration"):
        learner = ibps.Learner(mdp, gamma=0.95, **small)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # Fitted, the paper's preset, or a discount that keeps late steps: no warning.
        ibps.Learner(mdp, **small)
        ibps.Learner(mdp, preset="paper", gamma=0.95, **small)
        ibps.Learner(mdp, gamma=0.999, **small)
        again = pickle.loads(pickle.dumps(learner))
    assert again.settings == learner.settings
