"""ibps.run gives the records of `ibps run` with the same flags."""

import json
import subprocess

import gymnasium as gym
import numpy as np
import pytest

import ibps

FLAGS = dict(runs=2, interactions=3, seed=7, particles=300, thin=5, restarts=4, samples=2)


def cli_flags(opts: dict) -> list[str]:
    out = []
    for k, v in opts.items():
        if v is False:  # rejuvenate=False is --no-rejuvenate
            out.append(f"--no-{k.replace('_', '-')}")
        else:
            out += [f"--{k.replace('_', '-')}", str(v)]
    return out


def canonical(row: dict) -> str:
    return json.dumps(row, sort_keys=False, separators=(",", ":"))


def cli_rows(ibps_bin, tmp_path, extra):
    out = tmp_path / "cli.jsonl"
    subprocess.run(
        [ibps_bin, "run", *cli_flags(FLAGS), *extra, "--no-timing", "--quiet", "--out", str(out)],
        check=True, capture_output=True, text=True,
    )
    lines = out.read_text().splitlines()
    assert "header" in json.loads(lines[0])
    return out, lines[1:]


def with_shown(row: dict) -> dict:
    """A file's row as Python gives it: `shown` is left out of files when it is interaction + 1."""
    row.setdefault("shown", row["interaction"] + 1)
    return row


def assert_same_records(python_rows, cli_lines):
    assert len(python_rows) == len(cli_lines) == FLAGS["runs"] * FLAGS["interactions"]
    for row, line in zip(python_rows, cli_lines):
        # Byte for byte after a JSON round trip of both sides.
        assert canonical(row) == canonical(with_shown(json.loads(line)))


def test_same_records_as_the_command_on_the_grid_world(ibps_bin, tmp_path):
    out, lines = cli_rows(ibps_bin, tmp_path, [])
    rows = ibps.run(**FLAGS, timing=False)
    assert_same_records(rows, lines)
    assert list(rows[0])[:6] == ["setting", "run", "seed", "interaction", "true_utility",
                                 "optimal_true_utility"]
    assert "posterior_mean" in rows[0] and "posterior_mean" not in rows[-1]
    assert ibps.read_results(out) == rows
    header, again = ibps.read_results(out, header=True)
    assert again == rows and header["seed"] == FLAGS["seed"] and header["runs"] == FLAGS["runs"]


@pytest.mark.parametrize("settings", [
    dict(agent_noise="ridge-integrated:0.5", strategy="thompson", horizon=40, gamma=0.9),
    dict(agent_noise="ridge-integrated:learn", cant_tell=0.3, horizon=40, rejuvenate=False),
])
def test_same_records_as_the_command_on_frozenlake_with_other_settings(ibps_bin, tmp_path, settings):
    env = gym.make("FrozenLake-v1", map_name="4x4", is_slippery=True)
    mdp = ibps.Mdp.from_gymnasium(env)
    goal = np.zeros(mdp.dim)
    goal[15] = 1.0
    mdp.save(tmp_path / "frozenlake.json")
    (tmp_path / "goal.json").write_text(json.dumps({"format": "ibps-utility/1", "weights": goal.tolist()}))
    _, lines = cli_rows(
        ibps_bin, tmp_path,
        ["--mdp", str(tmp_path / "frozenlake.json"), "--utility", str(tmp_path / "goal.json"),
         "--expert-noise", "gaussian:0.1", "--posterior-all", *cli_flags(settings)],
    )
    rows = ibps.run(mdp, goal, **FLAGS, **settings, expert_noise="gaussian:0.1",
                    posterior_all=True, timing=False)
    assert_same_records(rows, lines)
    assert all("posterior_mean" in r for r in rows)


def test_results_do_not_depend_on_the_thread_count():
    one = ibps.run(**FLAGS, timing=False, threads=1)
    two = ibps.run(**FLAGS, timing=False, threads=2)
    assert one == two
    assert ibps.run(**{**FLAGS, "seed": 8}, timing=False) != one


def test_timing_is_recorded_by_default():
    rows = ibps.run(**{**FLAGS, "runs": 1})
    assert any(r["select_ms"] > 0 for r in rows)
    assert [r["interaction"] for r in rows] == [1, 2, 3]
    # the first demonstration and one per judgment
    assert [r["shown"] for r in rows] == [2, 3, 4]
    assert all(r["true_utility"] <= r["optimal_true_utility"] + 1e-12 for r in rows)
