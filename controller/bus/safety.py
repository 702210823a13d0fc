"""Safety pieces of the bus driver: step cap, error budget, stop on signals."""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable
from contextlib import contextmanager

import numpy as np

from controller.safety import clip


class StepLimiter:
    """Caps the change of each goal per cycle [rad] relative to the last goal sent."""

    def __init__(self, max_step: float):
        if not max_step > 0:
            raise ValueError(f"max_step must be > 0 rad, got {max_step!r}")
        self.max_step = float(max_step)
        self.last: np.ndarray | None = None  # (n,) [rad]

    def reset(self, q: np.ndarray) -> None:
        self.last = np.array(q, dtype=float)

    def limit(self, goal: np.ndarray) -> np.ndarray:
        if self.last is None:
            raise RuntimeError("StepLimiter.reset(present) must come before the first goal")
        out = self.last + clip(goal - self.last, -self.max_step, self.max_step)
        return out

    def commit(self, sent: np.ndarray) -> None:
        self.last = np.array(sent, dtype=float)


class ErrorBudget:
    """Communication failures are tolerated until `budget_s` has passed without a good
    cycle (ROBOTIS: 500 ms); then the driver stops the robot."""

    def __init__(self, budget_s: float = 0.5):
        self.budget_s = budget_s
        self.last_ok: float | None = None
        self.failures = 0  # since the last good cycle
        self.total_failures = 0

    def ok(self, now: float) -> None:
        self.last_ok, self.failures = now, 0

    def fail(self, now: float) -> bool:
        """Record a failed cycle; True when the budget is spent."""
        self.failures += 1
        self.total_failures += 1
        if self.last_ok is None:
            self.last_ok = now
        return now - self.last_ok > self.budget_s


@contextmanager
def stop_on_signals(on_stop: Callable[[str], None], signals=(signal.SIGINT, signal.SIGTERM)):
    """Within the block, SIGINT/SIGTERM call `on_stop(name)` (torque off) and then
    raise KeyboardInterrupt / SystemExit(128 + signum). Main thread only; elsewhere a no-op."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, _frame):
        name = signal.Signals(signum).name
        on_stop(f"received {name}")
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise SystemExit(128 + signum)

    old = {s: signal.signal(s, handler) for s in signals}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
