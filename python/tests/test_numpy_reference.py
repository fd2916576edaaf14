"""scripts/numpy_reference.py, the numpy session BENCHMARKS.md times ibps against, at a small scale."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "numpy_reference.py"


@pytest.fixture(scope="module")
def ref():
    spec = importlib.util.spec_from_file_location("numpy_reference", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_noise_model_is_eq_1(ref):
    m = 0.25
    z = np.array([-0.3, -0.25, -0.1, -1e-9, 0.0, 0.05, 0.2499, 0.25, 1.0])
    p = ref.ridge_integrated_p(z.copy(), m)
    inside = np.abs(z) < m
    a = np.abs(z[inside])
    closed = np.where(a > 0, 0.5 + z[inside] / (2 * m) * (1 + np.log(m / np.where(a > 0, a, 1))), 0.5)
    assert np.allclose(p[inside], closed, atol=1e-12)
    assert p[0] == 0.0 and p[1] == 0.0 and p[-1] == 1.0 and p[-2] == 1.0
    assert np.allclose(ref.ridge_integrated_p(-z, m), 1.0 - p, atol=1e-12)
    assert ref.ridge_integrated_log_p(np.array([-0.3]), m)[0] == -np.inf


def test_the_grid_world_is_the_papers(ref):
    p = ref.grid_world()
    assert np.allclose(p.sum(axis=2), 1.0)
    # from the centre, "up" reaches the cell above with probability 1/2 and stays otherwise
    assert p[12, 0, 7] == 0.5 and p[12, 0, 12] == 0.5
    # a move into a wall stays: the goal (upper right) going up or right
    assert p[4, 0, 4] == 1.0 and p[4, 3, 4] == 1.0
    world = ref.World(300, 0.95)
    optimal = world.policy_iteration(ref.distance_utility())
    u_bar = world.expected_features(optimal)
    assert abs(u_bar.sum() - 1.0) < 1e-12
    sampled = world.sample(np.tile(optimal, (400, 1)), 400, np.random.default_rng(0)).mean(axis=0)
    assert np.abs(sampled - u_bar).max() < 0.02


def test_a_small_session_learns_and_is_a_function_of_the_seed(ref, capsys):
    argv = ["--sessions", "1", "--seed", "3", "--particles", "1000", "--thin", "20", "--restarts", "10"]
    args = ref.parse(argv)
    rng = lambda: np.random.Generator(np.random.PCG64(np.random.SeedSequence(3).spawn(1)[0]))
    first = ref.session(args, rng())
    second = ref.session(args, rng())
    assert first["fraction"] > 0.9
    assert first["true_utility"] == second["true_utility"]
    assert first["rejuvenations"] >= 1
    assert ref.main(argv) == 0
    assert "session 0: true utility" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        ref.parse(["--thin", "0"])
