"""Mdp: construction, files, sampling."""

import json

import numpy as np
import pytest

import ibps


def test_the_paper_grid_world():
    mdp = ibps.Mdp.gridworld()
    assert (mdp.num_states, mdp.num_actions, mdp.dim) == (25, 5, 25)
    assert mdp.start == [(12, 1.0)]
    assert mdp.action_names == ["up", "down", "left", "right", "stay"]
    # "up" from the centre succeeds with probability 1/2.
    nxt, prob = mdp.transitions(12, 0)
    assert dict(zip(nxt.tolist(), prob.tolist())) == {7: 0.5, 12: 0.5}
    np.testing.assert_array_equal(mdp.features, np.eye(25))
    w = ibps.gridworld_utility()
    assert np.linalg.norm(w) == pytest.approx(1.0)
    assert int(np.argmax(w)) == 4


def test_a_smaller_grid():
    mdp = ibps.Mdp.gridworld(rows=2, cols=3, start=(0, 0), goal=(1, 2), success=1.0)
    assert (mdp.num_states, mdp.num_actions) == (6, 5)
    with pytest.raises(ValueError, match="invalid setting `gridworld`"):
        ibps.Mdp.gridworld(rows=2, cols=2, goal=(5, 5))


def test_a_grid_with_nearness_features():
    mdp = ibps.Mdp.gridworld(nearness=0.5)
    assert (mdp.num_states, mdp.dim) == (25, 25)
    phi = mdp.features
    # cell (0, 4) seen from the far corner (4, 0): 8 steps away
    assert phi[4, 4] == 1.0 and phi[20, 4] == 0.5**8 and phi[3, 4] == 0.5
    np.testing.assert_array_equal(phi, phi.T)
    # the same dynamics as one feature per cell
    assert mdp.transitions(12, 0)[0].tolist() == ibps.Mdp.gridworld().transitions(12, 0)[0].tolist()
    for bad in (0.0, 1.0, -0.5):
        with pytest.raises(ValueError, match="decay must lie in"):
            ibps.Mdp.gridworld(nearness=bad)
    with pytest.raises(ValueError, match="20 x 20"):
        ibps.Mdp.gridworld(rows=21, cols=21, nearness=0.5)


def test_sample_follows_the_model():
    mdp = ibps.Mdp.gridworld()
    states = mdp.sample(None, horizon=200, seed=3)
    assert states.dtype == np.int64 and states.shape == (200,)
    assert states[0] == 12
    for s, t in zip(states[:-1], states[1:]):
        # Every step of a grid-world trajectory moves at most one cell.
        (r1, c1), (r2, c2) = divmod(int(s), 5), divmod(int(t), 5)
        assert abs(r1 - r2) + abs(c1 - c2) <= 1
    np.testing.assert_array_equal(states, mdp.sample("random", 200, 3))
    assert not np.array_equal(states, mdp.sample(None, 200, 4))


def test_sample_a_policy():
    mdp = ibps.Mdp.gridworld(success=1.0)
    up = np.zeros(25, dtype=np.int32)
    states = mdp.sample(up, horizon=5, seed=0)
    assert states.tolist() == [12, 7, 2, 2, 2]
    assert mdp.sample([0] * 25, horizon=5, seed=0).tolist() == [12, 7, 2, 2, 2]


def test_optimal_policy_and_its_utility():
    mdp = ibps.Mdp.gridworld()
    w = ibps.gridworld_utility()
    best = mdp.optimal_policy(w)
    assert best.shape == (25,)
    v_best = mdp.expected_features(best) @ w
    stay = np.full(25, 4)
    assert v_best > mdp.expected_features(stay) @ w
    # No deterministic policy is better: try every single-state change of the optimum.
    for s in range(25):
        for a in range(5):
            p = best.copy()
            p[s] = a
            assert mdp.expected_features(p) @ w <= v_best + 1e-12


def test_json_round_trip(tmp_path):
    mdp = ibps.Mdp.gridworld()
    doc = mdp.to_dict()
    assert doc["format"] == "ibps-mdp/1"
    assert ibps.Mdp.from_dict(doc) == mdp
    assert ibps.Mdp.from_json(mdp.to_json()) == mdp
    path = tmp_path / "grid.json"
    mdp.save(path)
    assert json.loads(path.read_text()) == doc
    assert ibps.Mdp.load(path) == mdp
    assert ibps.Mdp.load(path) != ibps.Mdp.gridworld(success=0.6)
