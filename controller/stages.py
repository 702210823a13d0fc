"""What the loop needs of each stage: the actor source, the model stage and the sinks.

Typed `Protocol`s: a new source (a camera, a mocap stream) or sink (ROS 2) is any class
with these members; the loop reads nothing else of it. The implementations:
sources/replay.py `FileSource` and sources/udp.py `UdpSource`; model_stage.py
`InProcessModel` and model_process.py `ModelProcess`; sinks/sim.py `SimSink`,
sinks/bus.py `BusSink` and `VirtualRig`.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from controller.sources.sequencer import ActorFrame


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

    def start(self, q_rest: np.ndarray, root_pos: np.ndarray, root_quat: np.ndarray,
              now: float) -> np.ndarray:
        """Start at rest; -> the pose [rad] the commands start from."""

    def command(self, now: float, q: np.ndarray, root_pos: np.ndarray, root_quat: np.ndarray,
                actor: np.ndarray | None = None) -> None:
        """A safe command (n,) [rad], the root pose for display, the actor's joints (55, 3)."""

    def idle(self, now: float) -> None:
        """A tick with nothing new to send (a simulation keeps up with the clock)."""

    def torque_off(self, now: float) -> None:
        """E-stop."""

    def close(self) -> dict:
        """Stop; -> the sink's metrics for the report."""
