"""From loop-rate commands (30 Hz) to a sink's own rate (125 Hz on the servo bus).

Each new command starts a linear ramp from where the output is now to the command,
lasting one loop period; a sink samples it whenever it ticks. No extrapolation, so the
output never leaves the segment between two safe commands.
"""

from __future__ import annotations

import threading

import numpy as np


class Interpolator:
    def __init__(self, q0: np.ndarray, period: float):
        self.period = period
        self._a = self._b = np.asarray(q0, float).copy()
        self._t0 = -np.inf
        self._lock = threading.Lock()

    def push(self, t: float, q: np.ndarray) -> None:
        with self._lock:
            self._a = self._sample(t)
            self._b = np.asarray(q, float).copy()
            self._t0 = t

    def _sample(self, t: float) -> np.ndarray:
        x = 1.0 if self.period <= 0 else min(max((t - self._t0) / self.period, 0.0), 1.0)
        return self._a + x * (self._b - self._a)

    def sample(self, t: float) -> np.ndarray:
        with self._lock:
            return self._sample(t)

    @property
    def target(self) -> np.ndarray:
        with self._lock:
            return self._b.copy()
