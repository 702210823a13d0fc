"""The stream watchdog: silence -> hold -> blend to rest; frames back -> smooth resume.

States: "streaming"; "hold" once no frame has arrived for `timeout` [s] (the last command
is held, for `hold` [s]: a short dropout resumes from where the robot stood); "rest" while
blending from the held pose to the rest pose over `blend` [s] (smoothstep) and holding it
after; "resume" for `resume` [s] after frames return, blending
from where the watchdog left the robot to the live commands. The safety filter still
follows, so no jump can leave it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class WatchdogConfig:
    timeout: float = 0.2  # [s] of silence before holding
    hold: float = 0.3  # [s] the last pose is held before the blend to rest starts
    blend: float = 1.0  # [s] from the held pose to rest
    resume: float = 0.5  # [s] from the watchdog's pose back to the live commands


def smoothstep(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * (3 - 2 * x)


class Watchdog:
    def __init__(self, rest: np.ndarray, config: WatchdogConfig | None = None):
        self.config = config or WatchdogConfig()
        self.rest = np.asarray(rest, float)
        # The session starts at rest: the first frames resume from it smoothly.
        self.state = "rest"
        self.last_frame: float | None = None
        self._held: np.ndarray | None = None  # pose when the hold began
        self._out: np.ndarray | None = self.rest.copy()  # last pose the watchdog produced
        self._resume_from: np.ndarray | None = None
        self._resume_t = 0.0
        self.events: list[tuple[float, str]] = []

    def frame_arrived(self, now: float) -> None:
        if self.state in ("hold", "rest"):
            self._resume_from = self._out if self._out is not None else self.rest
            self._resume_t = now
            self._set("resume", now)
        self.last_frame = now

    def silent(self, now: float) -> bool:
        return self.last_frame is None or now - self.last_frame > self.config.timeout

    def __call__(self, now: float, command: np.ndarray | None) -> np.ndarray | None:
        """The target for this tick: `command` (the live one, None if none is new) as the
        watchdog lets it through; None = nothing new to send."""
        c = self.config
        if self.last_frame is not None and now - self.last_frame > c.timeout:
            if self.state in ("streaming", "resume"):
                self._held = self._out if self._out is not None else self.rest
                self._set("hold", now)
            silent = now - self.last_frame - c.timeout
            if self.state == "hold" and silent < c.hold:
                self._out = self._held.copy()
                return self._out.copy()
            self._set("rest", now)
            x = smoothstep((silent - c.hold) / c.blend)
            self._out = (1 - x) * self._held + x * self.rest
            return self._out.copy()
        if command is None:
            return None
        if self.state == "resume":
            x = smoothstep((now - self._resume_t) / c.resume)
            out = (1 - x) * self._resume_from + x * command
            if x >= 1.0:
                self._set("streaming", now)
        else:
            out = np.asarray(command, float)
        self._out = out
        return out.copy()

    def _set(self, state: str, now: float) -> None:
        if state != self.state:
            self.state = state
            self.events.append((now, state))
