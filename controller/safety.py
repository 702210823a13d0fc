"""The safety filter: the last stage before any sink; every joint command passes it.

Per command (at the loop rate): a NaN guard (a non-finite command is refused and the last
safe one held), a clamp to the joint limits (less a margin), and caps on joint velocity
and acceleration. Approaching a target, and always approaching a joint limit, the velocity
is held to what can still stop in time (v^2 / 2a + v dt / 2 <= distance): limits are never
hit at speed, and a target is reached with at most a few mrad of overshoot.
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
        # fastest speed that can still stop within |err| decelerating a*dt per step:
        # v^2 / 2a + v dt / 2 <= |err|
        adt = c.max_acceleration * dt
        v_stop = self._v_stop(np.abs(err), adt)
        v_want = np.sign(err) * np.minimum(np.abs(err) / dt, v_stop)
        v = np.clip(v_want, self.v - c.max_acceleration * dt, self.v + c.max_acceleration * dt)
        v = np.clip(v, -c.max_velocity, c.max_velocity)
        # never approach a joint limit faster than the acceleration cap can stop at it (a
        # target may jump closer than its stopping distance; a limit never does)
        v = np.minimum(v, self._v_stop(self.hi - self.q, adt))
        v = np.maximum(v, -self._v_stop(self.q - self.lo, adt))
        if np.any(np.abs(v - v_want) > 1e-9):
            self.counts["rate_limited"] += 1
        q = np.clip(self.q + v * dt, self.lo, self.hi)
        self.v = (q - self.q) / dt
        self.q = q
        return q.copy()

    def _v_stop(self, distance: np.ndarray, adt: float) -> np.ndarray:
        """Fastest speed [rad/s] from which steps v, v - a dt, v - 2 a dt, ... (down to 0)
        cover at most `distance` [rad]: with v = (m + f) a dt that is
        dt ((m + 1) v - a dt m (m + 1) / 2) <= distance, solved exactly per joint."""
        d = np.maximum(distance, 0.0) / self.dt  # [rad/s]
        approx = adt * (np.sqrt(0.25 + 2 * d / adt) - 0.5)
        best = np.minimum(d, adt * (1 - 1e-12))  # m = 0: one step covers it
        for dm in (-1, 0, 1):
            m = np.maximum(np.floor(approx / adt) + dm, 0.0)
            v = (d + adt * m * (m + 1) / 2) / (m + 1)
            ok = (v >= m * adt - 1e-12) & (v < (m + 1) * adt)
            best = np.where(ok, np.maximum(best, v), best)
        return best
