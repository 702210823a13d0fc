"""From loop-rate commands (30 Hz) to a sink's own rate (125 Hz on the servo bus).

Each new command starts a linear ramp from where the output is now to the command,
lasting one loop period, or, with `max_ramp`, as long as the commands now come apart (the
time since the previous one, at most `max_ramp`): a loop that falls behind on a loaded
host moves its robot on slower, not in bursts of full speed and holds (the safety filter
caps each command's step at a frame's worth of velocity). A sink samples it whenever it
ticks. No extrapolation, so the output never leaves the segment between two safe commands.
"""

from __future__ import annotations

import threading

import numpy as np


class Interpolator:
    def __init__(self, q0: np.ndarray, period: float, max_ramp: float | None = None):
        self.period = period
        self.max_ramp = period if max_ramp is None else max(max_ramp, period)
        self._ramp = period
        self._a = self._b = np.asarray(q0, float).copy()
        self._t0 = -np.inf
        self._lock = threading.Lock()

    def push(self, t: float, q: np.ndarray) -> None:
        with self._lock:
            self._a = self._sample(t)
            self._b = np.asarray(q, float).copy()
            self._ramp = min(max(t - self._t0, self.period), self.max_ramp)
            self._t0 = t

    def _sample(self, t: float) -> np.ndarray:
        x = 1.0 if self._ramp <= 0 else min(max((t - self._t0) / self._ramp, 0.0), 1.0)
        return self._a + x * (self._b - self._a)

    def sample(self, t: float) -> np.ndarray:
        with self._lock:
            return self._sample(t)

    @property
    def target(self) -> np.ndarray:
        with self._lock:
            return self._b.copy()
