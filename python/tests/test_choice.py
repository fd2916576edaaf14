"""The choice of the best of several demonstrations shown together: ask(k=K) and choose."""

import numpy as np
import pytest

import ibps


def started(small, seed=3, **settings):
    mdp = ibps.Mdp.gridworld()
    learner = ibps.Learner(mdp, seed=seed, **small, **settings)
    assert learner.ask(k=3) == ["random"]
    learner.tell(learner.features(mdp.sample(learner.ask(), 300, 0)))
    return mdp, learner


def test_a_noiseless_teacher_chooses_and_the_learner_learns(small):
    mdp, w = ibps.Mdp.gridworld(), ibps.gridworld_utility()
    _, learner = started(small, seed=4, no_dead_ends=True)
    optimum = mdp.expected_features(mdp.optimal_policy(w)) @ w
    np.testing.assert_array_equal(learner.ask(k=1)[0], learner.ask())
    before = learner.expected_features(learner.best_policy()) @ w
    for t in range(8):
        policies = learner.ask(k=3)
        assert 1 <= len(policies) <= 3
        # asking changes nothing
        for a, b in zip(policies, learner.ask(k=3)):
            np.testing.assert_array_equal(a, b)
        us = [learner.features(mdp.sample(p, 300, 10 * t + j)) for j, p in enumerate(policies)]
        scores = [u @ w for u in us]
        best = int(np.argmax(scores))
        choice = best if scores[best] > learner.u_best @ w else "kept"
        n = learner.n_demonstrations
        reports = learner.choose(us, choice)
        assert len(reports) == len(us)
        assert learner.n_demonstrations == n + len(us)
        if choice != "kept":
            np.testing.assert_array_equal(learner.u_best, us[best])
            assert learner.verdicts[n - 1] == "better"
            assert all(v == "worse" for v in learner.verdicts[n:])
    after = learner.expected_features(learner.best_policy()) @ w
    # measured: 0.012 before, the optimum 0.557 after 24 demonstrations (8 choices of 3)
    assert before < 0.5 * optimum < 0.8 * optimum < after
    # the history replays to the same posterior
    again = ibps.Learner.replay(mdp, learner.history(), seed=learner.seed, **learner.settings)
    np.testing.assert_array_equal(again.posterior_mean(), learner.posterior_mean())


def test_bad_choices_are_refused_and_change_nothing(small):
    mdp, learner = started(small)
    us = [learner.features(mdp.sample(p, 300, j)) for j, p in enumerate(learner.ask(k=2))]
    n, mean = learner.n_demonstrations, learner.posterior_mean()
    with pytest.raises(ValueError):
        learner.choose(us, len(us))  # no such new demonstration
    with pytest.raises(ValueError):
        learner.choose(us, -1)
    with pytest.raises(ValueError):
        learner.choose(us, "better")
    with pytest.raises(TypeError):
        learner.choose(us, True)
    with pytest.raises(TypeError):
        learner.choose(5, 0)
    with pytest.raises(ValueError):
        learner.choose([us[0], [np.nan] * 25], "kept")
    with pytest.raises(ValueError):
        learner.ask(k=0)
    with pytest.raises(ValueError):
        learner.ask(k=9)
    assert learner.n_demonstrations == n
    np.testing.assert_array_equal(learner.posterior_mean(), mean)
    # "can't tell" informs the posterior under the default c = 1/2, and is recorded only with c = 0
    reports = learner.choose(us, "cant_tell")
    assert len(reports) == 2 and all(set(r) >= {"ess"} for r in reports)
    assert learner.verdicts[-2:] == ["cant_tell", "cant_tell"]
    _, binary = started(small, cant_tell=0.0)
    us = [binary.features(mdp.sample(p, 300, j)) for j, p in enumerate(binary.ask(k=2))]
    assert binary.choose(us, "cant_tell") == [None] * len(us)
    # a fresh learner has no best so far to choose against
    fresh = ibps.Learner(mdp, **small)
    with pytest.raises(ValueError):
        fresh.choose(us, 0)


def test_a_choice_over_a_pool_takes_the_candidates_indices(small):
    angles = np.linspace(0.0, 3.0, 30)
    features = np.stack([np.cos(angles), np.sin(angles), 0.1 * (np.arange(30) % 3)], axis=1)
    pool = ibps.Pool(features)
    w = np.array([0.3, 0.9, 0.1])
    learner = ibps.Learner(pool, seed=2, **small)
    first = learner.ask(k=2)
    assert first == [learner.ask()]
    learner.tell(first[0])
    for _ in range(4):
        shown = learner.ask(k=3)
        assert shown == learner.ask(k=3) and len(set(shown)) == len(shown) <= 3
        assert all(isinstance(c, int) for c in shown)
        scores = features[shown] @ w
        best = int(np.argmax(scores))
        n = learner.n_demonstrations
        learner.choose(shown, best if scores[best] > learner.u_best @ w else "kept")
        assert learner.n_demonstrations == n + len(shown)
    # the history holds the candidates shown, in the order told
    assert sorted(d["candidate"] for d in learner.history()[-len(shown):]) == sorted(shown)
    with pytest.raises(ValueError):
        learner.choose([0, 1000], "kept")
    with pytest.raises(ValueError):
        learner.choose([0, -1], "kept")
    with pytest.raises(TypeError):
        learner.choose([0, True], "kept")
    again = ibps.Learner.replay(pool, learner.history(), seed=2, **small)
    assert again.ask(k=3) == learner.ask(k=3)
