"""What the loop needs of each stage: the actor source, the model stage, the sinks and
the observers that watch it.

Typed `Protocol`s: a new source (a camera, a mocap stream) or sink is any class with
these members; the loop reads nothing else of it and probes for nothing (a member a
stage has no use for is still declared: `fault = None`, `fall = None`, `measured_q()` -> None). The
implementations: sources/replay.py `FileSource`, sources/udp.py `UdpSource` (and the
capture source on it), sources/stream.py's VMC and BVH sources, sources/ros2.py
`Ros2Source`; model_stage.py `InProcessModel` and model_process.py `ModelProcess`;
sinks/sim.py `SimSink`, sinks/bus.py `BusSink` and `VirtualRig`, sinks/ros2.py
`Ros2Sink`; observers: sinks/view.py `LiveView` and `Ros2Sink` (which publishes what it
observes). The session recorder (sinks/recorder.py `Recorder`) is the loop's own
concrete part, with a `name` and a `fault` like these.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from controller.sources.sequencer import ActorFrame
from controller.telemetry import Telemetry


@runtime_checkable
class Clock(Protocol):
    virtual: bool  # True: time skips idle waits (replays only)

    def now(self) -> float:
        """[s]"""

    def sleep_until(self, t: float) -> None: ...


@runtime_checkable
class Source(Protocol):
    """Actor frames, in order, each with its arrival time."""

    name: str
    ended: bool  # no frame will come any more
    estop_requested: bool  # the stream asked for an e-stop
    fault: str | None  # None, or why the source stopped (its receiver thread died)

    def poll(self, timeout: float) -> list[ActorFrame]:
        """Every frame that arrived by now; waits up to `timeout` [s] when none has."""

    def stats(self) -> dict:
        """Counts for the report (frames, drops by reason)."""

    def close(self) -> None: ...


@runtime_checkable
class ModelStage(Protocol):
    """Actor frames in, reactor frames out, each tagged with the actor frame index it
    answers; computed inside the tick (`pending` always 0) or by a worker."""

    r: int  # frames per token
    lag: int  # actor frames after frame k before reactor frame k is out (r - 1; 0 anticipating)
    pending: int  # actor frames submitted and not yet answered
    in_process: bool

    def reset(self, start: int) -> None:
        """A new segment starts at actor frame `start`: forget the past."""

    def submit(self, first_index: int, poses: np.ndarray) -> None:
        """Actor frames `first_index`.. ((n, 56, 3))."""

    def collect(self) -> list[tuple[int, np.ndarray]]:
        """The (actor index, reactor pose (56, 3)) answers that came back since the last call."""

    def wait(self, timeout: float) -> bool:
        """Wait up to `timeout` [s] for an answer; whether one is there."""

    def stats(self) -> dict: ...

    def close(self) -> dict: ...


@runtime_checkable
class Sink(Protocol):
    """Takes loop-rate joint commands and runs at its own rate."""

    name: str
    measured: bool  # start() returns a measured pose (a real or virtual servo bus)
    fault: str | None  # None, or why the sink stopped
    fall: str | None  # None, or why and when the robot fell (a free-root simulation; others: None)

    def start(self, q_rest: np.ndarray, root_pos: np.ndarray, root_quat: np.ndarray,
              now: float) -> np.ndarray:
        """Start at rest; -> the pose [rad] the commands start from."""

    def command(self, now: float, q: np.ndarray, root_pos: np.ndarray, root_quat: np.ndarray,
                actor: np.ndarray | None = None) -> None:
        """A safe command (n,) [rad], the root pose for display, the actor's joints (55, 3)."""

    def idle(self, now: float) -> None:
        """A tick with nothing new to send (a simulation keeps up with the clock)."""

    def measured_q(self) -> np.ndarray | None:
        """The joint positions it measured last [rad] (the simulation's, the servos');
        None when it measures nothing (or has not yet)."""

    def torque_off(self, now: float) -> None:
        """E-stop."""

    def close(self) -> dict:
        """Stop; -> the sink's metrics for the report."""


@runtime_checkable
class Observer(Protocol):
    """Watches the loop without commanding anything (controller/telemetry.py): called in
    the loop's thread, so each call only hands its record on and returns at once."""

    def observe(self, rec: Telemetry) -> None:
        """Each commanded tick's record."""

    def event(self, t: float, what: str, info: dict) -> None:
        """A session event at session time `t` [s]: start, watchdog, stop, ..."""
