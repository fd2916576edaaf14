"""Mdp.from_gymnasium against hand-built models."""

import gymnasium as gym
import numpy as np
import pytest

import ibps

MAP_4X4 = ["SFFF", "FHFH", "FFFH", "HFFG"]
# FrozenLake's actions: 0 left, 1 down, 2 right, 3 up.
MOVES = {0: (0, -1), 1: (1, 0), 2: (0, 1), 3: (-1, 0)}


def frozenlake_by_hand(slippery: bool, success_rate: float = 1.0 / 3.0) -> dict:
    """FrozenLake 4x4 written from its rules, not from gymnasium: holes and the goal absorbing,
    a slippery move going the intended way with `success_rate` and to each side with the rest."""
    n = 4
    transitions = []
    for s in range(n * n):
        r, c = divmod(s, n)
        rows = []
        for a in range(4):
            if MAP_4X4[r][c] in "HG":
                rows.append([[s, 1.0]])
                continue
            if slippery:
                side = (1.0 - success_rate) / 2.0
                outcomes = [((a - 1) % 4, side), (a, success_rate), ((a + 1) % 4, side)]
            else:
                outcomes = [(a, 1.0)]
            probs: dict[int, float] = {}
            for b, p in outcomes:
                dr, dc = MOVES[b]
                nr, nc = min(max(r + dr, 0), n - 1), min(max(c + dc, 0), n - 1)
                t = nr * n + nc
                probs[t] = probs.get(t, 0.0) + p
            rows.append(sorted([t, p] for t, p in probs.items()))
        transitions.append(rows)
    return {
        "format": "ibps-mdp/1",
        "name": "frozenlake-4x4-by-hand",
        "num_states": n * n,
        "num_actions": 4,
        "start": [[0, 1.0]],
        "transitions": transitions,
    }


def assert_same_model(a: ibps.Mdp, b: ibps.Mdp) -> None:
    assert (a.num_states, a.num_actions, a.dim) == (b.num_states, b.num_actions, b.dim)
    assert a.start == b.start
    np.testing.assert_array_equal(a.features, b.features)
    for s in range(a.num_states):
        for act in range(a.num_actions):
            na, pa = a.transitions(s, act)
            nb, pb = b.transitions(s, act)
            np.testing.assert_array_equal(na, nb, err_msg=f"successors of ({s}, {act})")
            np.testing.assert_allclose(pa, pb, rtol=0, atol=1e-12, err_msg=f"probabilities of ({s}, {act})")


@pytest.mark.parametrize("slippery", [True, False])
def test_frozenlake_4x4_equals_the_hand_built_model(slippery):
    env = gym.make("FrozenLake-v1", map_name="4x4", is_slippery=slippery)
    converted = ibps.Mdp.from_gymnasium(env)
    assert_same_model(converted, ibps.Mdp.from_dict(frozenlake_by_hand(slippery)))
    assert converted.action_names == ["left", "down", "right", "up"]
    assert converted.state_names[5] == "(1, 1) H"
    assert converted.to_dict()["layout"]["rows"] == 4


def test_slippery_rows_merge_repeated_successors():
    # From the corner, "left" slips up (a wall: stays) or left (a wall: stays) or down:
    # gymnasium lists state 0 twice; the model has it once, with the probabilities added.
    env = gym.make("FrozenLake-v1", map_name="4x4", is_slippery=True)
    assert [o[1] for o in env.unwrapped.P[0][0]] == [0, 0, 4]
    nxt, prob = ibps.Mdp.from_gymnasium(env).transitions(0, 0)
    assert nxt.tolist() == [0, 4]
    assert prob == pytest.approx([2.0 / 3.0, 1.0 / 3.0], abs=1e-12)


def test_cliffwalking_goal_becomes_absorbing():
    # gymnasium's CliffWalking lets the goal state move on; a terminal state must absorb.
    env = gym.make("CliffWalking-v1")
    goal = 47
    moves_on = {o[1] for a in range(4) for o in env.unwrapped.P[goal][a]}
    assert moves_on != {goal}, "the premise: gymnasium's goal row is not absorbing"
    mdp = ibps.Mdp.from_gymnasium(env)
    for a in range(mdp.num_actions):
        nxt, prob = mdp.transitions(goal, a)
        assert nxt.tolist() == [goal] and prob.tolist() == [1.0]
    assert mdp.start == [(36, 1.0)]
    # The cliff is not terminal (it sends the agent back to the start): not absorbing.
    assert mdp.transitions(37, 0)[0].tolist() != [37]


def test_an_environment_without_a_model_is_a_value_error():
    class NoModel:
        pass

    with pytest.raises(ValueError, match="does not expose its model"):
        ibps.Mdp.from_gymnasium(NoModel())


def test_a_frozenlake_model_saves_and_loads(tmp_path):
    mdp = ibps.Mdp.from_gymnasium(gym.make("FrozenLake-v1"))
    path = tmp_path / "frozenlake.json"
    mdp.save(path)
    assert ibps.Mdp.load(path) == mdp
    assert ibps.Mdp.load(str(path)) == mdp


def test_features_given_replace_the_one_hot_ones():
    env = gym.make("FrozenLake-v1", map_name="4x4", is_slippery=True)
    one_hot = ibps.Mdp.from_gymnasium(env)
    # two features: the row and the column of the cell, scaled to [0, 1]
    phi = np.array([[r / 3.0, c / 3.0] for r in range(4) for c in range(4)])
    mdp = ibps.Mdp.from_gymnasium(env, features=phi)
    assert (mdp.dim, one_hot.dim) == (2, 16)
    np.testing.assert_array_equal(mdp.features, phi)
    for s in range(mdp.num_states):
        for act in range(mdp.num_actions):
            np.testing.assert_array_equal(mdp.transitions(s, act)[0], one_hot.transitions(s, act)[0])
            np.testing.assert_array_equal(mdp.transitions(s, act)[1], one_hot.transitions(s, act)[1])
    assert mdp.start == one_hot.start and mdp.state_names == one_hot.state_names


def test_features_of_the_wrong_shape_or_not_finite_are_value_errors():
    env = gym.make("FrozenLake-v1", map_name="4x4")
    with pytest.raises(ValueError, match="features has 15 rows, but env.unwrapped.P has 16 states"):
        ibps.Mdp.from_gymnasium(env, features=np.ones((15, 2)))
    bad = np.ones((16, 2))
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="features"):
        ibps.Mdp.from_gymnasium(env, features=bad)
