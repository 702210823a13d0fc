"""Filtering against per-frame IK jitter: the One-Euro filter (Casiez et al., CHI 2012).

A low-pass whose cutoff rises with the signal's speed: strong smoothing while a joint is
still (where jitter shows), little lag while it moves fast. `order` cascades that many
first-order stages with the same adaptive cutoff: for the same added keypoint error a
second-order low-pass removes about twice the joint acceleration of the classic filter.
With `beta = 0` the cutoff is fixed and the filter a critically damped low-pass; its lag
is `order * (1 - a) / a` frames, a = 1 / (1 + 1 / (2 pi min_cutoff dt)).

Used on retargeted joint angles (retarget) and on camera landmarks (marrs.mocap.fit), whose
samples come at the camera's own times: `__call__(x, dt=...)` takes the step of that sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class OneEuroConfig:
    min_cutoff: float = 1.5  # [Hz] cutoff at rest
    beta: float = 0.5  # cutoff increase per unit speed [Hz per rad/s]
    d_cutoff: float = 2.0  # [Hz] cutoff of the speed estimate
    order: int = 1  # cascaded low-pass stages (1: the classic One-Euro filter)


def _alpha(cutoff: np.ndarray, dt: float) -> np.ndarray:
    tau = 1.0 / (2.0 * np.pi * cutoff)
    return 1.0 / (1.0 + tau / dt)


class OneEuroFilter:
    """Filters a vector signal sampled every `dt` [s] (or at the step given per sample);
    state lives in the object."""

    def __init__(self, dt: float, config: OneEuroConfig | None = None):
        if not dt > 0:
            raise ValueError(f"filter period dt must be > 0 s, got {dt!r}")
        self.dt = float(dt)
        self.config = config or OneEuroConfig()
        if self.config.order < 1:
            raise ValueError(f"filter order must be >= 1, got {self.config.order}")
        self._a_d = _alpha(np.asarray(self.config.d_cutoff), self.dt)
        self.reset()

    def reset(self) -> None:
        self._y: np.ndarray | None = None  # last output
        self._dx: np.ndarray | None = None  # filtered speed (against the last output)
        self._stages: list[np.ndarray] = []

    def restart(self, x: np.ndarray, rows: np.ndarray) -> None:
        """Rows `rows` (a mask or indices over x's first axis) start afresh at `x`: the
        next sample passes through there as a first one does (several signals in one
        filter, each of which can come and go)."""
        if self._y is None:
            return
        x = np.asarray(x, dtype=float)
        self._y[rows] = x[rows]
        self._dx[rows] = 0.0
        for s in self._stages:
            s[rows] = x[rows]

    def __call__(self, x: np.ndarray, dt: float | None = None) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        dt = self.dt if dt is None else float(dt)
        if self._y is None:
            self._y, self._dx = x.copy(), np.zeros_like(x)
            self._stages = [x.copy() for _ in range(self.config.order)]
            return x.copy()
        c = self.config
        if not dt > 0:
            raise ValueError(f"filter step dt must be > 0 s, got {dt!r}")
        dx = (x - self._y) / dt  # speed against the last output, as the reference does
        a_d = self._a_d if dt == self.dt else _alpha(np.asarray(c.d_cutoff), dt)
        self._dx += a_d * (dx - self._dx)
        a = _alpha(c.min_cutoff + c.beta * np.abs(self._dx), dt)
        y = x
        for s in self._stages:
            s += a * (y - s)
            y = s
        self._y = y.copy()
        return y.copy()
