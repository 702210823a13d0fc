"""The safety filter: the last stage before any sink; every joint command passes it.

Per command (at the loop rate): a NaN guard (a non-finite command is refused and the last
safe one held), a clamp to the joint limits (less a margin), and caps on joint velocity
and acceleration. Approaching a target the velocity is also held to what can still stop
in time (v <= sqrt(2 a |error|)), so the acceleration cap does not overshoot.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from controller.errors import ControllerError


@dataclass(frozen=True)
class SafetyConfig:
    max_velocity: float = 4.0  # [rad/s] (XM430-W350 no-load speed 4.8 rad/s)
    max_acceleration: float = 40.0  # [rad/s^2]
    limit_margin: float = 0.02  # [rad] kept clear of each joint limit


class SafetyFilter:
    def __init__(self, limits: np.ndarray, dt: float, config: SafetyConfig | None = None):
        self.config = config or SafetyConfig()
        c = self.config
        limits = np.asarray(limits, float)
        if limits.ndim != 2 or limits.shape[1] != 2 or not (limits[:, 0] <= limits[:, 1]).all():
            raise ControllerError(f"joint limits must be (n, 2) with lower <= upper, got {limits.shape}")
        if c.max_velocity <= 0 or c.max_acceleration <= 0:
            raise ControllerError(f"velocity and acceleration caps must be > 0, got {c}")
        mid = limits.mean(1)
        half = np.maximum((limits[:, 1] - limits[:, 0]) / 2 - c.limit_margin, 0.0)
        self.lo, self.hi = mid - half, mid + half
        self.dt = dt
        self.q: np.ndarray | None = None  # last safe command [rad]
        self.v = np.zeros(len(limits))  # [rad/s]
        self.counts: Counter[str] = Counter()

    def reset(self, q: np.ndarray) -> np.ndarray:
        """Start from the measured/initial pose `q` (clamped), at rest."""
        q = np.asarray(q, float)
        if not np.isfinite(q).all():
            raise ControllerError("the initial pose is not finite")
        self.q = np.clip(q, self.lo, self.hi)
        self.v[:] = 0.0
        return self.q.copy()

    def __call__(self, target: np.ndarray) -> np.ndarray:
        """One command period: the safe command toward `target` [rad]."""
        if self.q is None:
            raise ControllerError("SafetyFilter.reset(q0) must be called before the first command")
        target = np.asarray(target, float)
        if target.shape != self.q.shape:
            raise ControllerError(f"command of shape {target.shape}, expected {self.q.shape}")
        self.counts["commands"] += 1
        if not np.isfinite(target).all():
            self.counts["nonfinite"] += 1
            target = self.q  # hold, decelerating
        c, dt = self.config, self.dt
        clamped = np.clip(target, self.lo, self.hi)
        if (clamped != target).any():
            self.counts["limit_clamped"] += 1
        err = clamped - self.q
        v_stop = np.sqrt(2 * c.max_acceleration * np.abs(err))
        v_want = np.sign(err) * np.minimum(np.abs(err) / dt, v_stop)
        v = np.clip(v_want, self.v - c.max_acceleration * dt, self.v + c.max_acceleration * dt)
        v = np.clip(v, -c.max_velocity, c.max_velocity)
        if np.any(np.abs(v - v_want) > 1e-9):
            self.counts["rate_limited"] += 1
        q = np.clip(self.q + v * dt, self.lo, self.hi)
        self.v = (q - self.q) / dt
        self.q = q
        return q.copy()
