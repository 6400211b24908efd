"""Thread count of the planner's cost kernel, chosen by timing it (robust to a busy machine).

The cost kernel shares the pieces out over numba's threads with a static split, and numba's
threading layer spin-waits at the end of each parallel region.  When another process holds one
of the cores, the thread that lands on it is descheduled for whole time slices while the other
spins, and a plan can take several times as long as with one thread
(``benchmarks/busy_core.py`` measures it).

:class:`ThreadTuner` keeps the faster of "all threads" and "one thread".  It runs at the current
choice, and every ``interval`` calls it probes the other for ``probe_calls`` calls and compares
the mean periods (start to next start) of the probe and of every call at the current choice since
the last probe (not only the few calls just before it, which on a busy core often hold none of
its slow calls).  The first probe comes after ``probe_calls`` calls (a busy core costs most at
the start).  A probe call that takes more than twice the current mean has lost a time slice: the
probe ends at once as lost.  A lost probe multiplies the interval by 4, and so does one clearly
slower (its mean above ``slow_ratio`` times the current one; a probe of fewer threads ends as
such after ``early_calls`` calls), one that was merely slower by 2 (up to ``max_interval``), so a
steady machine pays a few slow calls per thousand; a probe that wins switches and resets the
interval to ``probe_every``, so the planner follows the load; a probe of more threads lasts at
least ``probe_min_s`` (a short one is won by luck on a busy core).  A call at another thread
count than the call before it is not timed (its threads were asleep, and their first call is
about ten times slower than the next ones), nor is the gap around a call outside the optimiser
(``timed=False``), whose slow first call would otherwise decide the choice.

The tuner belongs to the planning run (a refinement stage adopts its coarse stage's tuner, see
:meth:`ThreadTuner.rebase`; no global state); numba's thread count is set only around the kernel
call and restored after it, and the cost is bit-identical for any thread count.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable
from typing import TypeVar

R = TypeVar("R")


class ThreadTuner:
    """Chooses between ``max_threads`` and 1 thread by timing the calls (module docstring).

    Parameters
    ----------
    max_threads : int
        numba's thread count when the problem was made (``numba.get_num_threads()``).
    probe_every : int
        Calls between probes after a switch (default 64).
    probe_calls : int
        Calls per probe (default 6).  Mean periods are compared, since on a busy core the cost
        is a heavy tail of calls that lose a whole time slice (the mean a few times the median).
    max_interval : int
        Longest interval between probes (default 4096).
    win_ratio : float
        The probed choice must be faster than this fraction of the current one (default 0.85).
    probe_min_s : float
        A probe of more threads than the current choice also lasts at least this long (default
        0.04 s, a few of the scheduler's periods): on a busy core a run of calls that miss the other
        process is common over a millisecond and rare over tens of them, so a short probe of two
        threads can win by luck and run the plan's next stage at the slow choice.  A probe of fewer
        threads needs no such length: its risk is a lost time slice, which ends it at once.
    slow_ratio : float
        A probe whose mean period exceeds this multiple of the current choice's is clearly slower
        (default 1.25): its interval grows 4x instead of 2x, and a probe of fewer threads ends
        after ``early_calls`` calls (default 3).  On an idle machine one thread is clearly slower and
        its probe ends early; on a busy one the probe of one thread is the faster and runs in full.
    early_calls : int
        See ``slow_ratio``.
    clock : callable
        Seconds (default :func:`time.perf_counter`; tests pass a fake).
    """

    def __init__(
        self,
        max_threads: int,
        *,
        probe_every: int = 64,
        probe_calls: int = 6,
        max_interval: int = 4096,
        win_ratio: float = 0.85,
        probe_min_s: float = 0.04,
        slow_ratio: float = 1.25,
        early_calls: int = 3,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.max_threads = max(1, int(max_threads))
        self.current = self.max_threads
        self.probe_every, self.probe_calls = int(probe_every), int(probe_calls)
        self.max_interval, self.win_ratio = int(max_interval), float(win_ratio)
        self.probe_min_s = float(probe_min_s)
        self.slow_ratio, self.early_calls = float(slow_ratio), int(early_calls)
        self._clock = clock
        self._interval = self.probe_calls  # the first probe early: a busy core costs most at the start
        self._since = 0
        self._base_sum, self._base_calls = 0.0, 0  # the current choice's calls since the last probe
        self._probe: list[float] = []
        self.switches = 0
        # (threads, start, counted) of the previous call; counted: it ran at the same count as the
        # call before it, with no untimed call between (see :meth:`call`)
        self._last: tuple[int, float, bool] | None = None

    def rebase(self) -> None:
        """Forget the timings, keep the choice (a new problem of another size adopts the tuner)."""
        self._base_sum, self._base_calls = 0.0, 0
        self._probe, self._since, self._last = [], 0, None

    def pause(self) -> None:
        """The caller does other work before the next call: the gap is no period (as after an
        untimed call)."""
        self._last = None

    def threads(self) -> int:
        """The thread count of the next call."""
        if self.max_threads == 1:
            return 1
        if self._since >= self._interval:  # probing the other choice
            return 1 if self.current > 1 else self.max_threads
        return self.current

    def record(self, n_threads: int, seconds: float) -> None:
        """Book ``seconds`` of one call made with ``n_threads`` (as :meth:`threads` chose)."""
        if self.max_threads == 1:
            return
        if n_threads == self.current:
            self._base_sum += seconds
            self._base_calls += 1
            self._since += 1
            return
        if self._since < self._interval:  # the tail of a probe that already ended
            return
        self._probe.append(seconds)
        base = self._base_sum / self._base_calls if self._base_calls else math.inf
        # a call that lost a time slice (> 2x the current mean) ends the probe as lost at once:
        # on a busy core such calls cost up to tens of ms, and a lucky run of short ones is no
        # evidence
        lost = seconds > 2.0 * base
        mean = statistics.fmean(self._probe)
        slower = mean > self.slow_ratio * base
        # fewer threads, clearly slower after a few calls: an idle machine, where every probe call
        # costs (a full probe of one thread would take a noticeable share of a one-shot plan)
        early = n_threads < self.current and len(self._probe) >= self.early_calls and slower
        short = len(self._probe) < self.probe_calls or (
            n_threads > self.current and math.fsum(self._probe) < self.probe_min_s
        )
        if short and not lost and not early:
            return
        if not lost and mean < self.win_ratio * base:
            self.current, self._interval = n_threads, self.probe_every
            self.switches += 1
        else:  # a probe lost to a time slice, or clearly slower, backs off faster
            self._interval = min((4 if lost or slower else 2) * self._interval, self.max_interval)
        self._probe, self._since = [], 0
        self._base_sum, self._base_calls = 0.0, 0

    def call(self, fn: Callable[[int], R], *, timed: bool = True) -> R:
        """Run ``fn(n_threads)`` with numba's thread count set to the chosen ``n_threads``.

        What is timed is the period from one call's start to the next one's: it includes the
        caller's serial work, which OpenMP threads still spinning after a parallel region slow
        down on a busy machine as much as they slow the region itself.  Not counted: the period
        of a call made at another thread count than the call before it (threads woken from their
        sleep: their first call is about ten times slower than the next ones), and anything across an
        untimed call (``timed=False``: a call outside the optimiser's loop, followed by other work
        of the caller's; it runs at the current choice and never probes).
        """
        import numba

        now = self._clock()
        if self._last is not None:
            last_n, last_t, counted = self._last
            if counted:
                self.record(last_n, now - last_t)
        n = self.threads() if timed else self.current
        self._last = (n, now, self._last is not None and self._last[0] == n) if timed else None
        saved = numba.get_num_threads()
        if n != saved:
            numba.set_num_threads(n)
        try:
            return fn(n)
        finally:
            if n != saved:
                numba.set_num_threads(saved)
