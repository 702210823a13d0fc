"""Filtering against per-frame IK jitter: the One-Euro filter (Casiez et al., CHI 2012).

A first-order low-pass whose cutoff rises with the signal's speed: strong smoothing
while a joint is still (where jitter shows), little lag while it moves fast.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class OneEuroConfig:
    min_cutoff: float = 1.5  # [Hz] cutoff at rest
    beta: float = 0.5  # cutoff increase per unit speed [Hz per rad/s]
    d_cutoff: float = 2.0  # [Hz] cutoff of the speed estimate


def _alpha(cutoff: np.ndarray, dt: float) -> np.ndarray:
    tau = 1.0 / (2.0 * np.pi * cutoff)
    return 1.0 / (1.0 + tau / dt)


class OneEuroFilter:
    """Filters a vector signal sampled every `dt` [s]; state lives in the object."""

    def __init__(self, dt: float, config: OneEuroConfig | None = None):
        if not dt > 0:
            raise ValueError(f"filter period dt must be > 0 s, got {dt!r}")
        self.dt = float(dt)
        self.config = config or OneEuroConfig()
        self.reset()

    def reset(self) -> None:
        self._x: np.ndarray | None = None
        self._dx: np.ndarray | None = None

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self._x is None:
            self._x, self._dx = x.copy(), np.zeros_like(x)
            return x.copy()
        c = self.config
        dx = (x - self._x) / self.dt
        a_d = _alpha(np.asarray(c.d_cutoff), self.dt)
        self._dx = self._dx + a_d * (dx - self._dx)
        cutoff = c.min_cutoff + c.beta * np.abs(self._dx)
        a = _alpha(cutoff, self.dt)
        self._x = self._x + a * (x - self._x)
        return self._x.copy()
