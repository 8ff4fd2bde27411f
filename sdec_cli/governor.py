"""``run.threads = 0``: every core while every core is faster, one thread when it is not.

Threads of one time step work in lockstep: they meet several times per step
(:mod:`sdec_cli.kernels.team`).  On a machine with as many other CPU-bound processes as cores, or a
virtual machine whose host gives it less than its cores, the operating system runs each thread
only part of the time, and a step waits for the thread that is not running: measured on the
2-core machine, 2 threads then ran at 0.08-1.05x of 1 thread (benchmarks/results.md,
"Threads").  No kernel can repair that, but the run can measure it: the results are the same
bits for every thread count, so the count may change between any two kernel calls.

:class:`Governor` does so.  It starts on every core; from time to time it makes one short call
(``PROBE_SECONDS`` of stepping) on the other count (1 thread if on all cores, all cores if on
1), compares its speed with that of the call just before, and keeps the faster count when it is
at least ``MARGIN`` faster (``MARGIN_TO_ONE`` for one thread).  A call in which the kernel found a thread missing its meetings
(:func:`sdec_cli.kernels.integrate.advance` then goes on with one thread) moves to one thread at once.  A probe that loses doubles the time to the next one (from
``PROBE_INTERVAL`` up to ``MAX_PROBE_INTERVAL``), so a machine whose state does not change
costs a few per cent of one probe every half minute; a probe that wins starts again from the
shortest interval.  Plain Python, no numba: the count is set through ``set_threads``.
"""

from __future__ import annotations

import time

# the first probe follows the first timed call (on a busy machine the first calls on every core
# ran at 1/15-1/50 of one thread: a short run must not spend its length there); this much
# stepping is enough to compare two speeds; after a probe that loses the next comes this much
# later, then twice as late each time
PROBE_SECONDS = 0.05
FIRST_PROBE_SECONDS = 0.0
PROBE_INTERVAL = 0.5
MAX_PROBE_INTERVAL = 30.0
# a count replaces the other only when this much faster (two calls' speeds differ by a few %
# on a quiet machine, more when the host of a virtual machine throttles it for a moment); one
# thread must win by more (wrongly on one thread, a quiet run loses half its speed until the
# next probe; wrongly on every core, a busy one loses little: the kernel goes on with thread 0)
MARGIN = 1.05
MARGIN_TO_ONE = 1.15
# calls shorter than this (the first call, one step) say nothing about the speed
MIN_CALL_SECONDS = 0.005


class Governor:
    """Chooses the thread count of each kernel call between 1 and ``cores``."""

    def __init__(self, cores: int, set_threads, alone=lambda: 0, clock=time.perf_counter):
        self.cores = cores
        self.set_threads = set_threads
        self.alone = alone  # steps the kernel made on one thread of the team so far
        self.alone_seen = alone()
        self.clock = clock
        self.current = cores
        self.count = cores  # the count of the coming call
        self.rate = {}      # steps per wall second of the last timed call at each count
        self.interval = FIRST_PROBE_SECONDS
        self.next_probe = None  # clock time; None before the first timed call
        self.probing = False
        self.seconds = {1: 0.0, cores: 0.0}  # stepping wall time at each count
        self.switches = 0

    def plan(self) -> bool:
        """Set the count of the next call; True when that call is a probe (keep it short)."""
        self.probing = (self.next_probe is not None and self.current in self.rate
                        and self.clock() >= self.next_probe)
        count = (1 if self.current == self.cores else self.cores) if self.probing else self.current
        if count != self.count:
            self.set_threads(count)
            self.count = count
        return self.probing

    def probe_steps(self, per_step: float) -> int:
        """Steps of a probe call, from the wall seconds per step of the calls so far: about
        ``PROBE_SECONDS`` at the probed count (on 1 thread a step takes up to ``cores`` times
        longer than on all)."""
        slower = self.cores if self.count == 1 else 1
        return max(1, int(PROBE_SECONDS / (per_step * slower)))

    def done(self, steps: int, seconds: float) -> None:
        """The call just made: ``steps`` steps in ``seconds`` of wall time."""
        self.seconds[self.count] += seconds
        alone, self.alone_seen = self.alone() - self.alone_seen, self.alone()
        if alone > 0 and self.count > 1:
            # the kernel found a thread missing the meetings and went on with one: so do we
            self.rate.pop(self.count, None)
            if self.current != 1:
                self.switches += 1
            self.current = 1
            self.interval = self._backed_off() if self.probing else PROBE_INTERVAL
            self.next_probe = self.clock() + self.interval
            return
        if seconds < MIN_CALL_SECONDS or steps <= 0:
            if self.probing:  # too short to tell: probe again at the next call
                self.next_probe = self.clock()
            return
        rate = steps / seconds
        self.rate[self.count] = rate
        if self.next_probe is None:
            self.next_probe = self.clock() + self.interval
        if not self.probing:
            return
        if rate > (MARGIN_TO_ONE if self.count == 1 else MARGIN) * self.rate[self.current]:
            self.current = self.count
            self.switches += 1
            self.interval = PROBE_INTERVAL
        else:
            self.interval = self._backed_off()
        self.next_probe = self.clock() + self.interval

    def _backed_off(self) -> float:
        """The interval after a probe that lost: twice the last, within the bounds."""
        return min(max(2.0 * self.interval, PROBE_INTERVAL), MAX_PROBE_INTERVAL)

    def summary(self) -> dict:
        """Stepping seconds on each count and the number of switches."""
        return {"threads_auto_switches": self.switches,
                "threads_one_wall_s": self.seconds[1],
                "threads_all_wall_s": self.seconds[self.cores]}
