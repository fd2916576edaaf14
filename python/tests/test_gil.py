"""Long calls release the GIL: another Python thread runs meanwhile."""

import threading
import time

import ibps


def progress_during(call):
    """How many times a second thread counted while `call` ran, and how long it ran."""
    count = 0
    stop = threading.Event()

    def counter():
        nonlocal count
        while not stop.is_set():
            count += 1
            time.sleep(0.001)

    thread = threading.Thread(target=counter)
    thread.start()
    time.sleep(0.05)  # let the counter start
    before = count
    started = time.perf_counter()
    call()
    elapsed = time.perf_counter() - started
    during = count - before
    stop.set()
    thread.join()
    return during, elapsed


def progress_during_a_long_call(make_call, at_least=0.3):
    """`progress_during` for the first of make_call(1), make_call(2), make_call(4), ... that runs
    at least `at_least` seconds, so the test does not depend on the machine's speed."""
    for scale in [2**k for k in range(9)]:
        during, elapsed = progress_during(make_call(scale))
        if elapsed >= at_least:
            return during, elapsed
    raise AssertionError(f"even the largest call took only {elapsed:.3f} s")


def test_a_second_thread_runs_during_ibps_run():
    during, elapsed = progress_during_a_long_call(
        lambda k: lambda: ibps.run(runs=1, interactions=5 * k, particles=2000, thin=20,
                                   restarts=10, threads=1)
    )
    # A thread that sleeps 1 ms per count counts dozens of times in 0.3 s when it can run;
    # with the GIL held for the whole call it could not count at all.
    assert during >= 10, (during, elapsed)


def test_a_second_thread_runs_during_ask():
    mdp = ibps.Mdp.gridworld()

    def make(k):
        learner = ibps.Learner(mdp, seed=0, particles=1000 * k, restarts=50, samples=10)
        learner.tell(learner.features(mdp.sample(None, 300, 0)))
        return learner.ask

    during, elapsed = progress_during_a_long_call(make)
    assert during >= 10, (during, elapsed)
