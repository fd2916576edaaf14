"""Errors are Python exceptions, with the command's messages; nothing panics."""

import json
import subprocess

import numpy as np
import pytest

import ibps

BAD_ROW = {
    "format": "ibps-mdp/1", "name": "bad", "num_states": 2, "num_actions": 1,
    "start": [[0, 1.0]],
    "transitions": [[[[0, 0.5], [1, 0.4]]], [[[1, 1.0]]]],
}


def cli_error(ibps_bin, *args) -> str:
    p = subprocess.run([ibps_bin, "run", "--quiet", *args], capture_output=True, text=True)
    assert p.returncode != 0
    return p.stderr


def test_a_missing_file_is_file_not_found(tmp_path):
    missing = tmp_path / "nope.json"
    with pytest.raises(FileNotFoundError) as e:
        ibps.Mdp.load(missing)
    assert e.value.filename == str(missing)
    with pytest.raises(FileNotFoundError):
        ibps.read_results(tmp_path / "nope.jsonl")
    with pytest.raises(OSError):
        ibps.Mdp.gridworld().save(tmp_path / "no-such-dir" / "m.json")


def test_an_invalid_mdp_is_a_value_error_with_the_commands_message(ibps_bin, tmp_path):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(BAD_ROW))
    with pytest.raises(ValueError) as e:
        ibps.Mdp.load(path)
    message = str(e.value)
    assert str(path) in message and "transitions[0][0]" in message and "0.9" in message
    utility = tmp_path / "u.json"
    utility.write_text(json.dumps({"format": "ibps-utility/1", "weights": [1, 0]}))
    assert message in cli_error(ibps_bin, "--mdp", str(path), "--utility", str(utility))
    with pytest.raises(ValueError, match="line 1, column"):
        ibps.Mdp.from_json("{not json")


def test_an_invalid_setting_is_a_value_error_with_the_commands_message(ibps_bin):
    mdp = ibps.Mdp.gridworld()
    for kwargs, flags in [
        ({"particles": 0}, ["--particles", "0"]),
        ({"gamma": 1.5}, ["--gamma", "1.5"]),
        ({"agent_noise": "ridge:-1"}, ["--agent-noise", "ridge:-1"]),
        ({"agent_noise": "wobbly"}, ["--agent-noise", "wobbly"]),
        ({"strategy": "greedy"}, ["--strategy", "greedy"]),
    ]:
        with pytest.raises(ValueError) as e:
            ibps.Learner(mdp, **kwargs)
        assert str(e.value) in cli_error(ibps_bin, *flags), kwargs
        with pytest.raises(ValueError) as again:
            ibps.run(**kwargs)
        assert str(again.value) == str(e.value)
    with pytest.raises(ValueError) as e:
        ibps.run(expert_noise="logistic:0")
    assert str(e.value) in cli_error(ibps_bin, "--expert-noise", "logistic:0")


def test_wrong_types_and_names_are_type_errors():
    mdp = ibps.Mdp.gridworld()
    with pytest.raises(TypeError, match="unexpected keyword argument `partcles`"):
        ibps.Learner(mdp, partcles=10)
    with pytest.raises(TypeError, match="`particles` must be an integer"):
        ibps.Learner(mdp, particles=10.5)
    with pytest.raises(TypeError, match="`rejuvenate` must be a bool"):
        ibps.Learner(mdp, rejuvenate="no")
    with pytest.raises(TypeError):
        ibps.Learner("not an mdp")


def test_calls_out_of_turn_and_bad_arguments_are_value_errors(small):
    mdp = ibps.Mdp.gridworld()
    learner = ibps.Learner(mdp, seed=1, **small)
    u = learner.features(mdp.sample(None, 300, 0))
    with pytest.raises(ValueError, match="first demonstration takes no verdict"):
        learner.tell(u, "better")
    with pytest.raises(ValueError, match="nothing to undo"):
        learner.undo()
    learner.tell(u)
    with pytest.raises(ValueError, match="needs a verdict"):
        learner.tell(u)
    with pytest.raises(ValueError, match="unknown verdict `maybe`"):
        learner.tell(u, "maybe")
    with pytest.raises(ValueError, match="has length 3, expected 25"):
        learner.tell([0.1, 0.2, 0.3], "better")
    with pytest.raises(ValueError, match="not finite"):
        learner.tell(np.full(25, np.nan), "better")
    with pytest.raises(ValueError, match="out of range"):
        learner.features([0, 25])
    with pytest.raises(ValueError, match="negative"):
        learner.features([0, -1])
    with pytest.raises(ValueError, match="at least one state"):
        learner.features([])
    with pytest.raises(ValueError, match="out of range"):
        mdp.sample([7] * 25)
    with pytest.raises(ValueError, match="policy has length 2"):
        mdp.sample([0, 0])
    with pytest.raises(ValueError, match="unknown behaviour"):
        mdp.sample("greedy")
    with pytest.raises(ValueError):
        mdp.transitions(25, 0)
    # The failed calls changed nothing.
    assert (learner.n_demonstrations, learner.n_judgments) == (1, 0)


def test_run_checks_its_arguments():
    mdp = ibps.Mdp.gridworld()
    with pytest.raises(ValueError, match="needs the expert's true utility"):
        ibps.run(mdp)
    with pytest.raises(ValueError, match="utility has length 2, expected 25"):
        ibps.run(mdp, [1.0, 0.0])
    with pytest.raises(ValueError, match="zero"):
        ibps.run(mdp, np.zeros(25))
    with pytest.raises(ValueError, match="runs must be from 1 to 100000, got 0"):
        ibps.run(runs=0)


def test_a_results_file_that_is_not_one_is_a_value_error(tmp_path):
    path = tmp_path / "r.jsonl"
    path.write_text('{"x": 1}\n')
    with pytest.raises(ValueError, match=f"{path}:1"):
        ibps.read_results(path)
