"""Ctrl-C interrupts long native calls at once; no Rust panic reaches Python; sizes and seeds
are checked before anything is allocated; a learner shared between threads works."""

import _thread
import math
import os
import signal
import threading
import time

import numpy as np
import pytest

import ibps

# Settings under which one `ask` takes about 2 s and one `tell` (which always rejuvenates) about
# 6 s on a 15 x 15 grid world, on one core of the development machine.
# A learner whose every tell renews its particles with the paper's chain of 4,000,000 steps (the
# default resample-move would finish before the interrupt).
SLOW = dict(particles=20000, thin=200, restarts=400, samples=40, ess_ratio=1.001, rejuvenation="paper")


@pytest.fixture(autouse=True)
def sigint_raises_keyboard_interrupt():
    """Ctrl-C raises KeyboardInterrupt in these tests whatever the process inherited: a shell
    that starts a job in the background (or under nohup) leaves SIGINT ignored, and Python then
    keeps it so, which would let an interrupted 100,000-interaction run go on for hours."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def interrupt_after(delay, how):
    """Sends SIGINT (or Python's simulated one) to this process from a timer thread."""
    if how == "kill":
        action = lambda: os.kill(os.getpid(), signal.SIGINT)  # noqa: E731
    else:
        action = _thread.interrupt_main
    timer = threading.Timer(delay, action)
    timer.start()
    return timer


def time_to_interrupt(call, delay=0.3, how="kill"):
    """Seconds from the interrupt to KeyboardInterrupt out of `call` (which must not finish
    before the interrupt)."""
    timer = interrupt_after(delay, how)
    started = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        call()
        pytest.fail("the call returned before the interrupt")  # pragma: no cover
    timer.join()
    return time.perf_counter() - started - delay


@pytest.mark.parametrize("how", ["kill", "interrupt_main"])
def test_ctrl_c_interrupts_run_within_a_second(how, small):
    # Thousands of interactions: minutes of work without the interrupt.
    late = time_to_interrupt(lambda: ibps.run(runs=2, interactions=100_000, **small), how=how)
    assert late < 1.0
    # The runs stopped too: each finishes its current interaction (a renewal of the particles
    # late in a session can take a tenth of a second), then no CPU is spent.
    time.sleep(0.5)
    cpu = time.process_time()
    time.sleep(0.5)
    assert time.process_time() - cpu < 0.05
    # The package still works afterwards.
    assert len(ibps.run(interactions=2, **small)) == 2


def slow_learner():
    mdp = ibps.Mdp.gridworld(rows=15, cols=15, start=(7, 7), goal=(0, 14))
    learner = ibps.Learner(mdp, seed=1, **SLOW)
    learner.tell(learner.features(mdp.sample(None, horizon=300, seed=0)))
    return mdp, learner


def test_ctrl_c_interrupts_ask_and_tell_and_leaves_the_learner_as_it_was():
    mdp, learner = slow_learner()
    assert time_to_interrupt(learner.ask) < 1.0
    u = learner.features(mdp.sample(None, horizon=300, seed=1))
    w = ibps.gridworld_utility(rows=15, cols=15, goal=(0, 14))
    verdict = "better" if u @ w > learner.u_best @ w else "worse"
    before = learner.posterior_mean()
    assert time_to_interrupt(lambda: learner.tell(u, verdict)) < 1.0
    assert learner.n_demonstrations == 1 and learner.posterior_mean().tobytes() == before.tobytes()
    assert time_to_interrupt(lambda: ibps.Learner.replay(mdp, [(u, None)] * 1, **SLOW).ask()) < 1.0


@pytest.mark.parametrize("big", [math.nan, math.inf, -math.inf, 1e308, -1e308])
def test_optimal_policy_never_panics(big):
    mdp = ibps.Mdp.gridworld()
    w = np.zeros(25)
    w[3] = big
    with pytest.raises(ValueError) as e:
        mdp.optimal_policy(w)
    assert "utility" in str(e.value)
    assert type(e.value).__name__ != "PanicException"
    # A large but harmless scale is fine, and gives the policy of the unit utility.
    u = ibps.gridworld_utility()
    assert np.array_equal(mdp.optimal_policy(u * 1e200), mdp.optimal_policy(u))


def test_horizons_and_sizes_are_checked_before_allocating(small):
    mdp = ibps.Mdp.gridworld()
    started = time.perf_counter()
    with pytest.raises(ibps.SettingsError, match="1000000000 is more than the 1000000 steps"):
        mdp.sample(None, horizon=10**9)
    with pytest.raises(ibps.SettingsError, match="horizon"):
        ibps.Learner(mdp, horizon=10**9, **small)
    with pytest.raises(ibps.SettingsError, match="horizon"):
        mdp.expected_features([0] * 25, horizon=10**9)
    with pytest.raises(ibps.SettingsError, match="horizon"):
        ibps.run(interactions=1, horizon=10**9, **small)
    with pytest.raises(ValueError, match="interactions must be at most"):
        ibps.run(interactions=10**12, **small)
    with pytest.raises(ValueError, match="more than the 200000 states"):
        ibps.gridworld_utility(rows=10**5, cols=10**5, goal=(0, 0))
    with pytest.raises(ibps.SettingsError, match="particles"):
        ibps.Learner(mdp, particles=10**8)
    big = ibps.Mdp.gridworld(rows=200, cols=100, start=(0, 0), goal=(199, 99))
    with pytest.raises(ValueError, match="the features of 20000 states x D = 20000 are more"):
        big.features
    assert time.perf_counter() - started < 5.0
    assert len(mdp.sample(None, horizon=10**6)) == 10**6


def test_negative_counts_are_value_errors_not_overflow(small):
    mdp = ibps.Mdp.gridworld()
    with pytest.raises(ibps.SettingsError, match="`horizon`: must be at least 1, got -5"):
        mdp.sample(None, horizon=-5)
    with pytest.raises(ibps.SettingsError, match="must be at least 1, got 0"):
        mdp.optimal_policy(ibps.gridworld_utility(), horizon=0)
    with pytest.raises(ibps.InvalidInputError, match="state must not be negative, got -1"):
        mdp.transitions(-1, 0)
    with pytest.raises(ValueError, match="runs must be from 1 to 100000, got -2"):
        ibps.run(runs=-2, **small)
    with pytest.raises(ValueError, match="interactions must not be negative, got -1"):
        ibps.run(interactions=-1, **small)
    with pytest.raises(ValueError, match="threads must not be negative, got -4"):
        ibps.run(interactions=1, threads=-4, **small)


@pytest.mark.parametrize("bad", [-1, 2**64, -(2**70)])
def test_seeds_are_checked_with_a_clear_message(bad, small):
    mdp = ibps.Mdp.gridworld()
    message = r"seed must be an integer from 0 to 2\*\*64 - 1, got " + str(bad)
    with pytest.raises(ibps.InvalidInputError, match=message):
        ibps.Learner(mdp, seed=bad, **small)
    with pytest.raises(ValueError, match=message):
        mdp.sample(None, seed=bad)
    with pytest.raises(ValueError, match=message):
        ibps.run(interactions=1, seed=bad, **small)
    with pytest.raises(ValueError, match=message):
        ibps.Learner.replay(mdp, [], seed=bad, **small)


def test_seed_types(small):
    mdp = ibps.Mdp.gridworld()
    assert ibps.Learner(mdp, seed=np.uint64(2**64 - 1), **small).seed == 2**64 - 1
    assert ibps.Learner(mdp, seed=np.int32(7), **small).seed == 7
    for bad in [1.5, "3", True]:
        with pytest.raises(TypeError, match="seed must be an integer"):
            ibps.Learner(mdp, seed=bad, **small)


def test_a_learner_shared_between_threads_works(small):
    mdp = ibps.Mdp.gridworld()
    w = ibps.gridworld_utility()
    shared = ibps.Learner(mdp, seed=4, **small)
    shared.tell(shared.features(mdp.sample(None, horizon=50, seed=0)))
    errors = []

    def worker(k):
        try:
            for t in range(4):
                b = shared.ask()
                u = shared.features(mdp.sample(b, horizon=50, seed=100 * k + t))
                best = shared.u_best
                shared.tell(u, "better" if u @ w > best @ w else "worse")
                shared.best_policy()
                _ = shared.ess, shared.history(), repr(shared)
        except Exception as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert shared.n_demonstrations == 1 + 3 * 4
