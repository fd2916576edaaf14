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


def test_a_second_thread_runs_during_ibps_run():
    during, elapsed = progress_during(
        lambda: ibps.run(runs=2, interactions=6, particles=2000, thin=20, restarts=10, threads=1)
    )
    assert elapsed > 0.2, "the call is too short to tell"
    # A thread that sleeps 1 ms per count counts at least ~10 times in 0.2 s when it can run;
    # with the GIL held for the whole call it could not count at all.
    assert during >= 10, (during, elapsed)


def test_a_second_thread_runs_during_ask():
    mdp = ibps.Mdp.gridworld()
    learner = ibps.Learner(mdp, seed=0, particles=3000, restarts=50, samples=10)
    learner.tell(learner.features(mdp.sample(None, 300, 0)))
    during, elapsed = progress_during(learner.ask)
    assert elapsed > 0.05, "the call is too short to tell"
    assert during >= 3, (during, elapsed)
