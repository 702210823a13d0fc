"""Clocks of the loop: wall time, or virtual time that skips idle waits.

`RealClock` is `time.perf_counter` and real sleeps. `VirtualClock` runs faster than real
time for replays and tests: waiting jumps ahead instantly, while the time spent computing
still passes at the real rate, so the latencies it reports are what the same work would
cost on a real-time stream (as long as the work keeps up with the frame rate).
"""

from __future__ import annotations

import time


class RealClock:
    virtual = False

    def now(self) -> float:
        return time.perf_counter()

    def sleep_until(self, t: float) -> None:
        while True:
            dt = t - time.perf_counter()
            if dt <= 0:
                return
            time.sleep(min(dt, 0.05))


class VirtualClock:
    virtual = True

    def __init__(self, start: float = 0.0):
        self._v, self._p0 = start, time.perf_counter()

    def now(self) -> float:
        return self._v + (time.perf_counter() - self._p0)

    def sleep_until(self, t: float) -> None:
        if t > self.now():
            self._v, self._p0 = t, time.perf_counter()


class Rate:
    """Deadlines every `period` [s]; `overrun()` says whether the current one has passed."""

    def __init__(self, clock, hz: float):
        self.clock, self.period = clock, 1.0 / hz
        self.next = clock.now() + self.period

    def wait(self) -> None:
        self.clock.sleep_until(self.next)
        self.advance()

    def advance(self) -> None:
        now = self.clock.now()
        self.next += self.period
        if self.next < now:  # fell behind: do not try to catch up with a burst of ticks
            self.next = now + self.period
