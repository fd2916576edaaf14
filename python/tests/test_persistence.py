"""Models and learners pickle and copy exactly; a history exports and replays a session."""

import copy
import pickle

import numpy as np
import pytest

import ibps


def session(small, n=6, seed=3, **extra):
    """A learner after `n` verdicts of a simulated teacher on the grid world, and its model."""
    mdp = ibps.Mdp.gridworld()
    w_star = ibps.gridworld_utility()
    learner = ibps.Learner(mdp, seed=seed, **{**small, **extra})
    learner.tell(learner.features(mdp.sample(learner.ask(), horizon=50, seed=0)))
    for t in range(1, n + 1):
        u = learner.features(mdp.sample(learner.ask(), horizon=50, seed=t))
        verdict = "better" if u @ w_star > learner.u_best @ w_star else "worse"
        if t == 2:
            verdict = "cant_tell"
        learner.tell(u, verdict)
    return mdp, learner


def same_learner(a, b):
    """Same next ask, best policy, posterior and history, bit for bit."""
    ask_a, ask_b = a.ask(), b.ask()
    assert isinstance(ask_a, np.ndarray) and np.array_equal(ask_a, ask_b)
    assert np.array_equal(a.best_policy(), b.best_policy())
    assert a.posterior_mean().tobytes() == b.posterior_mean().tobytes()
    assert a.ess == b.ess and a.verdicts == b.verdicts and a.seed == b.seed
    assert a.settings == b.settings
    ha, hb = a.history(), b.history()
    assert len(ha) == len(hb)
    for x, y in zip(ha, hb):
        assert x["features"].tobytes() == y["features"].tobytes()
        assert x["verdict"] == y["verdict"]
        assert (x["states"] is None) == (y["states"] is None)
        if x["states"] is not None:
            assert np.array_equal(x["states"], y["states"])


@pytest.mark.parametrize(
    "mdp",
    [
        ibps.Mdp.gridworld(),
        ibps.Mdp.gridworld(rows=3, cols=4, start=(1, 1), goal=(0, 3), success=0.8),
        ibps.Mdp.from_arrays(
            np.array([[[0.5, 0.5], [1.0, 0.0]], [[0.0, 1.0], [0.3, 0.7]]]),
            np.array([[1.0, 0.25], [0.1, 2.0]]),
            np.array([0.4, 0.6]),
            name="two",
            state_names=["a", "b"],
        ),
    ],
)
def test_an_mdp_pickles_and_copies_exactly(mdp):
    for other in (pickle.loads(pickle.dumps(mdp)), copy.deepcopy(mdp), copy.copy(mdp)):
        assert other == mdp
        assert other.to_json() == mdp.to_json()
        assert other.features.tobytes() == mdp.features.tobytes()


def test_a_learner_pickles_exactly(small):
    mdp, learner = session(small)
    restored = pickle.loads(pickle.dumps(learner))
    same_learner(learner, restored)
    assert restored.mdp == mdp
    # And both go on the same way.
    states = mdp.sample(learner.ask(), horizon=50, seed=99)
    u = learner.features(states)
    assert restored.features(states).tobytes() == u.tobytes()
    assert learner.tell(u, "worse") == restored.tell(u, "worse")
    same_learner(learner, restored)


def test_a_fresh_and_a_learnt_noise_model_pickle(small):
    for agent_noise in ["ridge-integrated:learn", "logistic:0.05"]:
        _, learner = session(small, n=3, agent_noise=agent_noise, competence_prior=None)
        same_learner(learner, pickle.loads(pickle.dumps(learner)))
    fresh = ibps.Learner(ibps.Mdp.gridworld(), seed=2**64 - 1, **small)
    again = pickle.loads(pickle.dumps(fresh))
    assert again.ask() == "random" and again.n_demonstrations == 0 and again.seed == 2**64 - 1


def test_a_deep_copy_is_exact_and_independent(small):
    mdp, learner = session(small)
    twin = copy.deepcopy(learner)
    same_learner(learner, twin)
    before = twin.posterior_mean()
    u = learner.features(mdp.sample(learner.ask(), horizon=50, seed=42))
    learner.tell(u, "better")
    assert twin.n_demonstrations == learner.n_demonstrations - 1
    assert twin.posterior_mean().tobytes() == before.tobytes()
    assert copy.copy(learner).n_demonstrations == learner.n_demonstrations


def test_settings_round_trip_into_the_constructor(small):
    mdp = ibps.Mdp.gridworld()
    for extra in [
        {},
        {"agent_noise": "ridge:0.1", "strategy": "thompson", "gamma": 0.9, "normalize": False},
        {"agent_noise": "ridge-integrated:learn", "cant_tell": 0.5},
        {"competence_prior": [0.1, 1.5], "sampler": "lanes", "proposal": "adaptive"},
    ]:
        learner = ibps.Learner(mdp, seed=5, **small, **extra)
        settings = learner.settings
        assert isinstance(settings["agent_noise"], str)
        assert set(settings) == set(ibps.Learner.setting_names())
        again = ibps.Learner(mdp, seed=learner.seed, **settings)
        assert again.settings == settings
    # The serde form of a results header's `learner` is taken too.
    header_form = {"model": "ridge", "param": 0.1}
    assert ibps.Learner(mdp, agent_noise=header_form, **small).settings["agent_noise"] == "ridge:0.1"


def test_history_holds_features_verdicts_and_states(small):
    mdp, learner = session(small, n=4)
    history = learner.history()
    assert len(history) == learner.n_demonstrations == 5
    assert history[0]["verdict"] is None
    assert [h["verdict"] for h in history[1:]] == learner.verdicts
    for h in history:
        # Every demonstration came from learner.features(states): the states are known.
        assert h["states"].dtype == np.int64 and len(h["states"]) == 50
        assert learner.features(h["states"]).tobytes() == h["features"].tobytes()
    # Features computed elsewhere carry no states.
    u = learner.features(mdp.sample(learner.ask(), horizon=50, seed=7)) * 1.0
    learner.features([0, 1])  # a later, different call: the told u is not its result
    learner.tell(u, "worse")
    assert learner.history()[-1]["states"] is None
    learner.undo()
    assert len(learner.history()) == 5


def test_replay_rebuilds_the_learner(small):
    mdp, learner = session(small)
    replayed = ibps.Learner.replay(mdp, learner.history(), seed=learner.seed, **learner.settings)
    same_learner(learner, replayed)
    # (features, verdict) pairs work too, and plain lists.
    pairs = [(h["features"].tolist(), h["verdict"]) for h in learner.history()]
    again = ibps.Learner.replay(mdp, pairs, seed=learner.seed, **learner.settings)
    assert np.array_equal(again.ask(), learner.ask())
    assert again.posterior_mean().tobytes() == learner.posterior_mean().tobytes()
    # Another seed is another learner.
    other = ibps.Learner.replay(mdp, learner.history(), seed=learner.seed + 1, **learner.settings)
    assert other.posterior_mean().tobytes() != learner.posterior_mean().tobytes()


def test_a_bad_history_names_the_demonstration(small):
    mdp, learner = session(small, n=2)
    history = learner.history()
    history[2]["verdict"] = None
    with pytest.raises(ibps.OutOfTurnError, match=r"history\[2\]"):
        ibps.Learner.replay(mdp, history, seed=learner.seed, **small)
    history = learner.history()
    history[1]["features"] = history[1]["features"][:3]
    with pytest.raises(ValueError, match=r"history\[1\]\[\"features\"\] has length 3, expected 25"):
        ibps.Learner.replay(mdp, history, **small)
    with pytest.raises(TypeError, match=r"history\[0\]"):
        ibps.Learner.replay(mdp, [3], **small)
