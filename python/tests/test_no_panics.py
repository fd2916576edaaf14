"""No input makes the native code's panic reach Python: every call below, on odd values, either
works or raises an ordinary exception (never pyo3's PanicException, a BaseException)."""

import itertools
import math

import numpy as np
import pytest

import ibps

ODD_FLOATS = [math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, 0.0, -0.0, 1e-300]
ODD_INTS = [0, 1, -1, 2**31, 2**63, 10**7]


def outcome(call):
    """None when `call` works, else the exception; fails on anything but an Exception."""
    try:
        call()
    except Exception as e:  # noqa: BLE001 - the point of the test
        return e
    except BaseException as e:  # pragma: no cover - PanicException lands here
        pytest.fail(f"{type(e).__name__} reached Python: {e}")
    return None


def test_odd_numbers_into_a_model(small):
    mdp = ibps.Mdp.gridworld()
    for x in ODD_FLOATS:
        w = np.full(25, x)
        outcome(lambda: mdp.optimal_policy(w))
        outcome(lambda: mdp.optimal_policy(w, gamma=x))
        outcome(lambda: mdp.expected_features([0] * 25, gamma=x))
        outcome(lambda: ibps.Mdp.gridworld(success=x))
        outcome(lambda: ibps.lemma1_constant(x))
        outcome(lambda: ibps.run(mdp, w, interactions=1, **small))
    for n in ODD_INTS:
        outcome(lambda: mdp.sample([n] * 25, horizon=5))
        outcome(lambda: mdp.transitions(n, n))
        outcome(lambda: mdp.expected_features([0] * 25, horizon=n))
        outcome(lambda: ibps.Mdp.gridworld(rows=n, cols=2, start=(0, 0), goal=(0, 1)))
        outcome(lambda: ibps.gridworld_utility(rows=2, cols=n, goal=(0, 0)))
    for p in [np.zeros((1, 1, 1)), np.ones((2, 1, 2)) / 2, np.full((2, 2, 2), 0.5)]:
        for start in [None, 0, 1, [1.0, 0.0], [0.5, 0.5]]:
            outcome(lambda: ibps.Mdp.from_arrays(p, start=start))
    outcome(lambda: ibps.Mdp.from_arrays(np.ones((1, 1, 1)), np.zeros((1, 0))))
    outcome(lambda: ibps.Mdp.from_arrays(np.ones((1, 1, 1)), np.zeros((1, 1))))


def test_odd_settings_and_demonstrations(small):
    mdp = ibps.Mdp.gridworld()
    names = ["particles", "thin", "restarts", "k_max", "samples", "horizon", "chains"]
    for name, n in itertools.product(names, [0, 1, 2**40]):
        outcome(lambda: ibps.Learner(mdp, **{**small, name: n}))
    for name, x in itertools.product(["ess_ratio", "d_min", "d_max", "gamma", "cant_tell"], ODD_FLOATS):
        outcome(lambda: ibps.Learner(mdp, **{**small, name: x}))
    for x in ODD_FLOATS:
        learner = ibps.Learner(mdp, seed=1, **small)
        outcome(lambda: learner.tell(np.full(25, x)))
        outcome(lambda: learner.tell(np.full(25, 0.04)))
        outcome(lambda: learner.tell(np.full(25, x), "better"))
        outcome(lambda: learner.tell(np.zeros(25), "worse"))
        outcome(learner.ask)
        outcome(learner.best_policy)
        outcome(learner.undo)
        outcome(lambda: learner.features([]))
        outcome(lambda: learner.features([10**6]))
    # The same features over and over, and contradicting verdicts under a noiseless model.
    strict = ibps.Learner(mdp, seed=2, agent_noise="noiseless", **small)
    u = strict.features(mdp.sample(None, horizon=30))
    strict.tell(u)
    v = strict.features(mdp.sample(None, horizon=30, seed=1))
    for verdict in ["better", "worse", "better", "worse", "cant_tell"]:
        outcome(lambda: strict.tell(v, verdict))
        outcome(lambda: strict.tell(u, verdict))
        outcome(strict.ask)
        outcome(strict.best_policy)


@pytest.mark.parametrize("worker", [True, False])
def test_a_panic_becomes_an_internal_error(worker):
    from ibps import _ibps

    with pytest.raises(ibps.InternalError, match="internal error in the native engine: boom 42") as e:
        _ibps._panic("boom 42", worker)
    assert isinstance(e.value, ValueError) and isinstance(e.value, ibps.Error)
    # The package goes on working.
    assert ibps.Mdp.gridworld().num_states == 25
