"""Models from numpy arrays, and array arguments checked with messages that name the place."""

import math

import numpy as np
import pytest

import ibps


def grid_arrays(mdp):
    """The dense transition array, features and start distribution of a model."""
    s, a = mdp.num_states, mdp.num_actions
    p = np.zeros((s, a, s))
    for i in range(s):
        for j in range(a):
            nxt, prob = mdp.transitions(i, j)
            p[i, j, nxt] = prob
    start = np.zeros(s)
    for i, q in mdp.start:
        start[i] = q
    return p, mdp.features, start


def test_from_arrays_is_the_same_model():
    grid = ibps.Mdp.gridworld()
    p, phi, start = grid_arrays(grid)
    mdp = ibps.Mdp.from_arrays(p, phi, start)
    assert (mdp.num_states, mdp.num_actions, mdp.dim) == (25, 5, 25)
    for i in range(25):
        for j in range(5):
            for x, y in zip(mdp.transitions(i, j), grid.transitions(i, j)):
                assert np.array_equal(x, y)
    w = ibps.gridworld_utility()
    assert np.array_equal(mdp.optimal_policy(w), grid.optimal_policy(w))
    # One-hot by default, a start state by index, and integer arrays taken as floats.
    one_hot = ibps.Mdp.from_arrays(p, start=12)
    assert one_hot.start == [(12, 1.0)] and np.array_equal(one_hot.features, np.eye(25))
    tiny = ibps.Mdp.from_arrays(np.array([[[1, 0]], [[0, 1]]]), np.array([[1], [2]]), name="t")
    assert tiny.name == "t" and tiny.dim == 1 and tiny.start == [(0, 1.0)]


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda p, f, s: p.__setitem__((3, 1, 4), math.nan), r"transitions\[3, 1, 4\]: nan is not finite"),
        (lambda p, f, s: p.__setitem__((0, 0, 0), math.inf), r"transitions\[0, 0, 0\]: inf is not finite"),
        (lambda p, f, s: p.__setitem__((2, 4, 1), -0.5), r"transitions\[2, 4, 1\]: probability -0.5 is negative"),
        (lambda p, f, s: f.__setitem__((7, 2), -math.inf), r"features\[7, 2\]: -inf is not finite"),
        (lambda p, f, s: s.__setitem__(5, math.nan), r"start\[5\]: nan is not finite"),
    ],
)
def test_from_arrays_names_the_bad_number(change, message):
    p, phi, start = grid_arrays(ibps.Mdp.gridworld())
    phi = phi.copy()
    change(p, phi, start)
    with pytest.raises(ibps.InvalidInputError, match=message):
        ibps.Mdp.from_arrays(p, phi, start)


def test_from_arrays_checks_shapes_and_sums():
    p, phi, start = grid_arrays(ibps.Mdp.gridworld())
    with pytest.raises(ValueError, match=r"transitions must be a 3-D array, got an array of shape \(25, 5\)"):
        ibps.Mdp.from_arrays(p[:, :, 0], phi, start)
    with pytest.raises(ValueError, match=r"shape \(S, A, S\), got \(25, 5, 24\)"):
        ibps.Mdp.from_arrays(p[:, :, 1:], phi, start)
    with pytest.raises(ValueError, match=r"features has 24 rows"):
        ibps.Mdp.from_arrays(p, phi[1:], start)
    with pytest.raises(ValueError, match=r"start has length 3, expected 25"):
        ibps.Mdp.from_arrays(p, phi, [1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"start: state 25 out of range"):
        ibps.Mdp.from_arrays(p, phi, 25)
    q = p.copy()
    q[4, 2] *= 0.5
    with pytest.raises(ValueError, match=r"transitions\[4\]\[2\]: probabilities sum to 0.5"):
        ibps.Mdp.from_arrays(q, phi, start)
    with pytest.raises(TypeError, match="transitions must be a 3-D array of numbers"):
        ibps.Mdp.from_arrays([[["x"]]])


def test_from_dict_takes_arrays_and_names_nan():
    grid = ibps.Mdp.gridworld()
    doc = grid.to_dict()
    doc["features"] = np.eye(25)
    doc["start"] = [[np.int64(12), np.float64(1.0)]]
    assert ibps.Mdp.from_dict(doc).optimal_policy(ibps.gridworld_utility()).shape == (25,)
    doc["features"] = np.eye(25)
    doc["features"][3, 4] = math.nan
    with pytest.raises(ibps.InvalidInputError, match=r"features\[3\]\[4\]: nan is not finite"):
        ibps.Mdp.from_dict(doc)
    doc = grid.to_dict()
    doc["transitions"][0][1][0][1] = math.inf
    with pytest.raises(ValueError, match=r"transitions\[0\]\[1\]\[0\]\[1\]: inf is not finite"):
        ibps.Mdp.from_dict(doc)


def test_vectors_say_what_shape_they_need(small):
    mdp = ibps.Mdp.gridworld()
    learner = ibps.Learner(mdp, **small)
    u = learner.features(mdp.sample(None, horizon=20))
    with pytest.raises(ValueError, match=r"features must be a 1-D array .*shape \(2, 25\)"):
        learner.tell(np.stack([u, u]))
    with pytest.raises(ValueError, match=r"features has length 24, expected 25"):
        learner.tell(u[1:])
    bad = u.copy()
    bad[6] = math.nan
    with pytest.raises(ValueError, match=r"features\[6\]: nan is not finite"):
        learner.tell(bad)
    assert learner.n_demonstrations == 0
    with pytest.raises(ValueError, match=r"utility\[0\]: nan is not finite"):
        mdp.optimal_policy([math.nan] + [0.0] * 24)
    with pytest.raises(ValueError, match=r"utility must be a 1-D array"):
        mdp.optimal_policy(np.zeros((5, 5)))
    with pytest.raises(ValueError, match=r"utility\[1\]: -inf is not finite"):
        ibps.run(mdp, [0.0, -math.inf] + [0.0] * 23, interactions=1, **small)
