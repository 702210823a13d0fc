"""The common part of the live mocap sources (VMC, BVH broadcast, the camera's capture):
a receiver thread turns what arrives into SMPL-X poses at their sample times; those are
resampled onto the 30 fps grid (marrs.mocap.clip.StreamResampler) and sequenced like UDP
frames (gaps filled or a new segment, duplicates dropped, late frames counted). What
cannot be read is dropped and counted by reason in `rejected`."""

from __future__ import annotations

import socket
import threading
import time
from collections import Counter, deque
from urllib.parse import parse_qsl

import numpy as np

from controller.errors import ControllerError
from controller.sources.frame import BadPacket, Packet, check_pose
from controller.sources.receiver import bind_udp, start_receiver, take_frames
from controller.sources.sequencer import ActorFrame, Sequencer
from controller.sources.udp import receive_datagrams
from marrs.mocap.clip import FPS, StreamResampler


class StreamSource:
    def __init__(self, name: str, clock=None, fps: float = FPS):
        self.name = name
        self.sequencer = Sequencer()
        self.rejected: Counter[str] = Counter()
        self.counts: Counter[str] = Counter()  # what the stream carried besides poses
        self.ended = False
        self.estop_requested = False
        self.fault: str | None = None  # set if the receiver thread dies (controller/sources/receiver.py)
        self._now = clock.now if clock is not None else time.perf_counter
        self._frames: deque[ActorFrame] = deque()
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._resampler = StreamResampler(fps)
        self._thread: threading.Thread | None = None
        self.sock: socket.socket | None = None  # a UDP listener's (listen_udp) or a TCP client's

    def listen_udp(self, host: str, port: int, on_datagram) -> None:
        """Bind a UDP socket and hand each datagram to `on_datagram(data, arrival)` from
        the receiver thread."""
        self.sock = bind_udp(host, port, self.name)
        self.address = self.sock.getsockname()
        self._start(lambda: receive_datagrams(self, on_datagram))

    def _start(self, target) -> None:
        self._thread = start_receiver(self, target, self.name)

    def deliver(self, t: float, pose: np.ndarray, arrival: float) -> int:
        """A pose (56, 3) sampled at `t` [s]; returns how many 30 fps frames it released."""
        n = 0
        for k, t_k, p in self._resampler.push(t, pose):
            try:
                frame = check_pose(np.asarray(p, dtype=np.float32))
            except BadPacket as e:
                self.rejected[e.reason] += 1
                continue
            with self._cond:
                out = self.sequencer.accept(Packet("frame", k & 0xFFFFFFFF, t_k, frame), arrival)
                self._frames.extend(out)
                n += len(out)
                self._cond.notify_all()
        return n

    def reject(self, reason: str) -> None:
        self.rejected[reason] += 1

    def poll(self, timeout: float) -> list[ActorFrame]:
        """Every frame queued by now; waits up to `timeout` [s] for one when none is."""
        return take_frames(self, timeout)

    def stats(self) -> dict:
        return {"source": self.name, **dict(self.sequencer.counts), **dict(self.counts),
                "rejected": dict(self.rejected), "rejected_total": sum(self.rejected.values()),
                "fault": self.fault}

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        if self.sock is not None:
            self.sock.close()


def split_spec(spec: str, scheme: str) -> tuple[str, dict[str, str]]:
    """'scheme://HOST:PORT?a=1&b=2' -> ('HOST:PORT', {'a': '1', 'b': '2'})."""
    rest = spec[len(scheme) + 3:]
    address, _, query = rest.partition("?")
    try:
        options = dict(parse_qsl(query, keep_blank_values=True, strict_parsing=bool(query)))
    except ValueError:
        raise ControllerError(f"source {spec!r}: options after '?' are name=value pairs joined "
                              "by '&'") from None
    return address, options
