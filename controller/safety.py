"""The safety filter: the last stage before any sink; every joint command passes it.

Per command: a NaN guard (a non-finite command is refused and the last safe one held), a
clamp to the joint limits (less a margin), and caps on joint velocity and acceleration
over the wall-clock time since the previous command (at most one frame period: commands
closer together get proportionally smaller steps, so the caps hold per second whatever
the command timing). Approaching a target, and always approaching a joint limit, the
velocity is held to what can still stop in time (v^2 / 2a + v dt / 2 <= distance): limits
are never hit at speed, and a target is reached with at most a few mrad of overshoot.

`RateLimiter` is that rule alone, for any time step; the bus driver runs it again on the
wall clock of its own writes (controller/bus/driver.py), so what reaches the servos
holds the same caps.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from controller.errors import ControllerError

# np.clip's ufunc without its Python-level dispatch (~5 us a call on 20 joints); the same
# function np.clip ends in for float arrays with both bounds given
clip = getattr(getattr(getattr(np, "_core", None), "umath", None), "clip", None) or np.clip


@dataclass(frozen=True)
class SafetyConfig:
    max_velocity: float = 4.0  # [rad/s] (XM430-W350 no-load speed 4.8 rad/s)
    max_acceleration: float = 40.0  # [rad/s^2]
    limit_margin: float = 0.02  # [rad] kept clear of each joint limit


class RateLimiter:
    """Joint positions moved toward a target under a velocity cap [rad/s] and an
    acceleration cap [rad/s^2] over a time step dt [s], inside [lo, hi], with the exact
    discrete stopping rule toward the target and the limits. The stopping rule assumes the
    coming steps may be as long as `dt_max` [s] (the longest step a caller uses), so a
    target or limit is not overshot whatever the steps. `propose` computes without
    changing state; `accept` makes a proposal the new state (a caller that failed to send
    it does not)."""

    def __init__(self, lo, hi, max_velocity: float, max_acceleration: float, dt_max: float):
        if not (max_velocity > 0 and max_acceleration > 0):
            raise ControllerError(f"velocity and acceleration caps must be > 0, got {max_velocity}, "
                                  f"{max_acceleration}")
        self.lo, self.hi = np.asarray(lo, float), np.asarray(hi, float)
        self.max_velocity, self.max_acceleration = float(max_velocity), float(max_acceleration)
        self.dt_max = float(dt_max)
        self.q: np.ndarray | None = None  # [rad]
        self.v = np.zeros(len(self.lo))  # [rad/s]

    def reset(self, q) -> np.ndarray:
        self.q = np.clip(np.asarray(q, float), self.lo, self.hi)
        self.v = np.zeros(len(self.lo))
        return self.q.copy()

    def propose(self, target, dt: float, v_prev: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, bool]:
        """(q, v, limited): the step toward `target` over `dt`; `limited` when a cap bound."""
        if dt <= 1e-6:  # no time has passed: nothing may move
            return self.q.copy(), self.v.copy(), False
        v_prev = self.v if v_prev is None else v_prev
        a, vmax = self.max_acceleration, self.max_velocity
        q0, lo, hi = self.q, self.lo, self.hi
        err = clip(target, lo, hi) - q0
        adt = a * dt
        h = max(dt, self.dt_max)  # the stopping rule's step: the longest coming step
        abs_err = np.abs(err)
        # the three stopping speeds (toward the target, the upper and the lower limit) in
        # one call: _v_stop is elementwise, so this is exactly three calls' worth
        n = len(q0)
        stop = _v_stop(np.concatenate((abs_err, hi - q0, q0 - lo)), a * h, h)
        v_want = np.sign(err) * np.minimum(abs_err / dt, stop[:n])
        v = clip(v_want, v_prev - adt, v_prev + adt)
        v = clip(v, -vmax, vmax)
        # never approach a joint limit faster than the acceleration cap can stop at it (a
        # target may jump closer than its stopping distance; a limit never does)
        v = np.minimum(v, stop[n : 2 * n])
        v = np.maximum(v, -stop[2 * n :])
        limited = bool((np.abs(v - v_want) > 1e-9).any())
        q = clip(q0 + v * dt, lo, hi)
        return q, (q - q0) / dt, limited

    def accept(self, q: np.ndarray, v: np.ndarray) -> None:
        self.q, self.v = np.asarray(q, float).copy(), np.asarray(v, float).copy()


_DM = np.array([[-1.0], [0.0], [1.0]])  # the candidates m - 1, m, m + 1 of _v_stop, as rows


def _v_stop(distance: np.ndarray, adt: float, dt: float) -> np.ndarray:
    """Fastest speed [rad/s] from which steps v, v - a dt, v - 2 a dt, ... (down to 0)
    cover at most `distance` [rad]: with v = (m + f) a dt that is
    dt ((m + 1) v - a dt m (m + 1) / 2) <= distance, solved exactly per joint."""
    d = np.maximum(distance, 0.0) / dt  # [rad/s]
    approx = adt * (np.sqrt(0.25 + 2 * d / adt) - 0.5)
    best = np.minimum(d, adt * (1 - 1e-12))  # m = 0: one step covers it
    # the three candidates around the estimate at once, (3, n); then taken in order
    m = np.maximum(np.floor(approx / adt) + _DM, 0.0)
    v = (d + adt * m * (m + 1) / 2) / (m + 1)
    ok = (v >= m * adt - 1e-12) & (v < (m + 1) * adt)
    for k in range(3):
        np.maximum(best, v[k], out=best, where=ok[k])
    return best


class SafetyFilter:
    """`dt` is the frame period [s]: the longest time step one command may use. Call with
    `now` [s] (the loop's clock) and the step is the time since the previous command, up
    to `dt`; without it, every call is one full period."""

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
        self.rate = RateLimiter(self.lo, self.hi, c.max_velocity, c.max_acceleration, dt)
        self._t: float | None = None  # time of the last command [s]
        self.counts: Counter[str] = Counter()

    @property
    def q(self) -> np.ndarray | None:
        """The last safe command [rad]."""
        return self.rate.q

    @property
    def v(self) -> np.ndarray:
        return self.rate.v

    def reset(self, q: np.ndarray, now: float | None = None) -> np.ndarray:
        """Start from the measured/initial pose `q` (clamped), at rest."""
        q = np.asarray(q, float)
        if not np.isfinite(q).all():
            raise ControllerError("the initial pose is not finite")
        self._t = now
        return self.rate.reset(q)

    def __call__(self, target: np.ndarray, now: float | None = None) -> np.ndarray:
        """The safe command toward `target` [rad], issued at `now` [s]."""
        if self.q is None:
            raise ControllerError("SafetyFilter.reset(q0) must be called before the first command")
        target = np.asarray(target, float)
        if target.shape != self.q.shape:
            raise ControllerError(f"command of shape {target.shape}, expected {self.q.shape}")
        self.counts["commands"] += 1
        if not np.isfinite(target).all():
            self.counts["nonfinite"] += 1
            target = self.q  # hold, decelerating
        dt = self.dt if now is None or self._t is None else min(max(now - self._t, 0.0), self.dt)
        if now is not None:
            self._t = now
        if (np.clip(target, self.lo, self.hi) != target).any():
            self.counts["limit_clamped"] += 1
        q, v, limited = self.rate.propose(target, dt)
        self.counts["rate_limited"] += limited
        self.rate.accept(q, v)
        return q.copy()
