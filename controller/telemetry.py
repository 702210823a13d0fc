"""What the loop tells its observers (the live view, the ROS 2 publisher) after each
command: one `Telemetry` record per commanded tick, and the session's events.

An observer (controller.stages.Observer) has

    observer.observe(rec: Telemetry)         # in the loop's thread: must return at once
    observer.event(t, what, info)             # start, watchdog, e-stop, ... (a no-op is fine)

and whoever made it closes it after the loop (the session closes the live view; the ROS 2
sink closes as a sink).

`observe` runs inside the tick (its time is the loop's `observe` stage), so an observer
only hands the record to its own thread or process and drops it when that one is behind:
a slow or absent viewer loses view updates, never commands.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# the safety filter's counters that are clamps (controller/safety.py)
CLAMPS = ("limit_clamped", "rate_limited", "nonfinite")
# watchdog state -> what the operator is shown
MODES = {"streaming": "running", "resume": "running", "hold": "holding", "rest": "holding"}


def mode_of(watchdog_state: str, estop: bool) -> str:
    """'running', 'holding' or 'e-stop'."""
    return "e-stop" if estop else MODES.get(watchdog_state, "holding")


@dataclass(frozen=True)
class Telemetry:
    t: float  # session time of the command [s]
    index: int | None  # reactor frame commanded (None: the watchdog's hold or blend)
    q: np.ndarray  # the safe joint command [rad]
    measured: np.ndarray | None  # joint positions a sink measured (sim or servos) [rad]
    root: np.ndarray  # (7,) root position [m] and quaternion (w, x, y, z), MuJoCo world
    actor: np.ndarray | None  # (55, 3) actor joint positions in the robot's world [m]
    actor_pose: np.ndarray | None  # (56, 3) the newest actor frame (ReGenNet rows)
    reactor_pose: np.ndarray | None  # (56, 3) the generated reactor frame commanded
    latency: float | None  # arrival of the actor frame -> this command [s]
    stages: dict[str, float]  # this tick's stage times [s]
    clamps: dict[str, int]  # the safety filter's counters so far
    watchdog: str  # the watchdog's state
    mode: str  # running | holding | e-stop
    commands: int  # commands so far
    deadline_misses: int  # so far
