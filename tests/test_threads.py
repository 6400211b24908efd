"""The thread tuner of the fused kernel (planning.threads): it keeps the faster choice, follows a
change of load, probes rarely on a steady machine, and leaves numba's thread count as it was."""

import numba
import pytest

from morphquad.planning.kernels.threads import ThreadTuner


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def drive(tuner, clock, cost_by_threads, calls):
    """Run ``calls`` calls whose duration depends on the thread count; return the counts used."""
    used = []

    def fn(n):
        used.append(n)
        clock.t += cost_by_threads(n)
        return n

    for _ in range(calls):
        tuner.call(fn)
    return used


def test_idle_machine_keeps_all_threads_and_probes_rarely():
    clock = FakeClock()
    tuner = ThreadTuner(2, clock=clock)
    used = drive(tuner, clock, lambda n: 1.0 if n == 2 else 1.6, 5000)
    assert tuner.current == 2 and tuner.switches == 0
    # probes double their interval: 6, 12, ... 2048 -> only a handful of one-thread calls, 7 per
    # probe (its first call, at a new thread count, is not counted)
    assert used.count(1) <= 7 * 10
    assert used[-2000:].count(1) <= 7


def test_a_clearly_slower_probe_of_one_thread_ends_early_and_backs_off_fourfold():
    """Idle, one thread 1.5x slower: each probe runs its untimed first call and 3 timed ones, and
    the intervals grow 6, 24, 96, 384 (a one-shot plan of ~340 calls pays 3 probes, not 5)."""
    clock = FakeClock()
    tuner = ThreadTuner(2, clock=clock)
    used = drive(tuner, clock, lambda n: 1.0 if n == 2 else 1.5, 600)
    ones = [i for i, n in enumerate(used) if n == 1]
    assert tuner.current == 2 and tuner.switches == 0
    # (a first call and the first after a change of thread count are not counted)
    assert len(ones) == 4 * 4 and ones[::4] == [7, 36, 137, 526]
    # merely slower (1.2x, below slow_ratio): full probes of 7 calls, intervals doubling
    clock, tuner = FakeClock(), ThreadTuner(2, clock=clock)
    used = drive(tuner, clock, lambda n: 1.0 if n == 2 else 1.2, 600)
    ones = [i for i, n in enumerate(used) if n == 1]
    assert ones[:7] == list(range(7, 14)) and ones[7] > 14 and tuner.switches == 0


def test_a_thread_count_change_and_an_untimed_call_are_not_periods():
    """The first call after a change of thread count (threads woken from sleep) and the gap around
    an untimed call (the caller's own work between optimiser runs) are not counted: a slow
    start-up call no longer makes one thread look faster."""
    clock = FakeClock()
    tuner = ThreadTuner(2, clock=clock)
    first = {"n": 0}

    def cost(n):
        first["n"] += 1
        return 20.0 if first["n"] == 1 else (1.0 if n == 2 else 1.6)  # a slow first call

    used = drive(tuner, clock, cost, 400)
    assert tuner.current == 2 and tuner.switches == 0 and used[-100:].count(1) <= 7
    # a long untimed gap (dense checks between rounds) is not a period either
    for _ in range(20):
        tuner.call(lambda n: n, timed=False)
        clock.t += 50.0
        drive(tuner, clock, lambda n: 1.0 if n == 2 else 1.6, 10)
    assert tuner.current == 2 and tuner.switches == 0


def test_busy_core_switches_to_one_thread_and_back_when_it_frees():
    clock = FakeClock()
    tuner = ThreadTuner(2, clock=clock)
    busy = {"on": True}
    used = drive(tuner, clock, lambda n: (5.0 if busy["on"] else 1.0) if n == 2 else 1.6, 200)
    assert tuner.current == 1 and tuner.switches == 1
    assert used[:6].count(2) == 6 and used[-50:].count(2) <= 6  # slow until the first probe only
    busy["on"] = False
    drive(tuner, clock, lambda n: 1.0 if n == 2 else 1.6, 200)
    assert tuner.current == 2 and tuner.switches == 2


def test_single_thread_never_probes():
    clock = FakeClock()
    tuner = ThreadTuner(1, clock=clock)
    assert set(drive(tuner, clock, lambda n: 1.0, 500)) == {1}


def test_numba_thread_count_restored_even_on_error():
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("numba has one thread here (NUMBA_NUM_THREADS=1)")
    saved = numba.get_num_threads()
    tuner = ThreadTuner(2)
    tuner.current = 1  # a call at one thread sets numba's count around the call only
    seen = []

    def boom(n):
        seen.append(numba.get_num_threads())
        raise RuntimeError("kernel failed")

    with pytest.raises(RuntimeError):
        tuner.call(boom)
    assert seen == [1] and numba.get_num_threads() == saved


def test_a_lucky_short_run_of_fast_two_thread_calls_does_not_win_the_probe():
    """On a busy core, two-thread calls are often fast for a millisecond or two (the other process
    descheduled) and slow after it; a probe of more threads lasts ``probe_min_s``, so it meets the
    slow ones and the tuner stays at one thread.  With the minimum at 0 the same run switches."""

    def run(probe_min_s):
        clock = FakeClock()
        tuner = ThreadTuner(2, clock=clock, probe_min_s=probe_min_s)
        tuner.current = 1
        streak = {"n": 0}

        def cost(n):
            if n == 1:
                streak["n"] = 0
                return 1e-3
            streak["n"] += 1
            return 5e-4 if streak["n"] <= 8 else 5e-3  # fast for 8 calls, then the hog is back

        drive(tuner, clock, cost, 400)
        return tuner

    assert run(0.0).switches >= 1
    tuned = run(0.04)
    assert tuned.switches == 0 and tuned.current == 1


def test_a_heavy_tail_at_two_threads_is_seen_over_the_whole_stretch():
    """On a busy core most two-thread calls are fast and one in 12-24 loses a time slice (30 ms
    against 0.5 ms; 1 ms at one thread).  The comparison takes the mean of every call since the
    last probe, not of the six just before it, which often hold no slow call: whatever the phase
    of the slow calls, the tuner switches to one thread early and stays (the six-call window
    stayed at two threads for 1964 of 2000 calls with some phases)."""
    for period in (12, 16, 24):
        for phase in range(period):
            clock = FakeClock()
            tuner = ThreadTuner(2, clock=clock)
            count = {"n": 0}

            def cost(n, period=period, phase=phase, count=count):  # seconds
                if n == 1:
                    return 1e-3
                count["n"] += 1
                return 30e-3 if count["n"] % period == phase else 0.5e-3

            used = drive(tuner, clock, cost, 2000)
            assert tuner.current == 1, (period, phase)
            assert used.count(2) <= 150, (period, phase, used.count(2))
