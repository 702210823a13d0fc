"""BVH broadcast as an actor source: `bvh://HOST:PORT?skeleton=FILE.bvh`, as Axis Studio /
Axis Neuron send it ("BVH broadcasting", text format): one BVH motion line per frame,
optionally led by the avatar's index and name and closed by "||".

The stream carries no hierarchy, so `skeleton=` names a BVH file of the performer's
(exported from the same software: same joints, same channels); the name map, unit and
axes come from it as for files (names=, unit=, up=, forward=). `transport=tcp` (default)
connects to the sender's server at HOST:PORT (Axis Studio listens on 7002) and reconnects
when it drops; `transport=udp` listens on HOST:PORT. A frame whose value count is not the
hierarchy's, or that holds a word or a non-finite value, is dropped and counted.

The text carries no time either: frame n is stamped anchor + n x the skeleton file's Frame
Time (`fps=` to say the rate), steadier than arrival times; the anchor moves to the
arrival whenever the two part by more than 0.5 s (a paused or retimed sender).
"""

from __future__ import annotations

import re
import socket

import numpy as np

from controller.errors import ControllerError
from controller.sources.stream import StreamSource
from marrs.mocap.bvh import is_number, read_bvh
from marrs.mocap.retarget import BvhRetarget, load_names

DEFAULT_PORT = 7002
_SPLIT = re.compile(rb"\|\||\n")
ANCHOR_SLACK = 0.5  # [s]
MAX_PENDING = 1 << 20  # bytes without a frame end before the buffer is dropped


class BvhStreamSource(StreamSource):
    def __init__(self, host: str, port: int, skeleton: str, transport: str = "tcp",
                 names: str | None = None, unit: str | float = "auto", up: str | None = None,
                 forward: str | None = None, fps: float | None = None, clock=None,
                 connect_timeout: float = 2.0):
        if transport not in ("tcp", "udp"):
            raise ControllerError(f"bvh:// transport {transport!r}: use tcp or udp")
        super().__init__(f"bvh://{host}:{port}", clock)
        self.retarget = BvhRetarget(read_bvh(skeleton), load_names(names), unit, up, forward)
        self.channels = self.retarget.bvh.motion.shape[1]
        self.frame_time = 1.0 / fps if fps else self.retarget.bvh.frame_time
        self._anchor: tuple[float, int] | None = None  # (arrival, frame number)
        self._n = 0
        self.transport, self.host, self.port = transport, host, port
        if transport == "udp":
            self.listen_udp(host, port, lambda data, arrival: self.feed(data, arrival, final=True))
        else:
            self.sock = self._connect(connect_timeout)
            self.address = (host, port)
            self._start(self._receive_tcp)

    def _connect(self, timeout: float) -> socket.socket:
        try:
            s = socket.create_connection((self.host, self.port), timeout=timeout)
        except OSError as e:
            raise ControllerError(f"cannot connect to the BVH broadcast at {self.host}:{self.port} "
                                  f"({e.strerror or e}); is the sender's TCP server on?") from None
        s.settimeout(0.05)
        return s

    def _receive_tcp(self) -> None:
        pending = b""
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                data = b""
            if not data:  # the sender went away: wait for it to come back
                self.counts["disconnects"] += 1
                self.sock.close()
                pending = b""
                while not self._stop.is_set():
                    try:
                        self.sock = self._connect(0.5)
                        break
                    except ControllerError:
                        self._stop.wait(0.5)
                continue
            pending = self.feed(pending + data, self._now())

    def feed(self, data: bytes, arrival: float, final: bool = False) -> bytes:
        """Frames in `data`; returns the unfinished tail (none when `final`)."""
        pieces = _SPLIT.split(data)
        tail = b"" if final else pieces.pop()
        for piece in pieces:
            if piece.strip():
                self.frame(piece, arrival)
        if final and tail.strip():
            self.frame(tail, arrival)
            tail = b""
        if len(tail) > MAX_PENDING:
            self.reject("oversize")
            tail = b""
        return tail

    def frame(self, text: bytes, arrival: float) -> None:
        try:
            tokens = text.decode("ascii").split()
        except UnicodeDecodeError:
            self.reject("text")
            return
        values = _numbers_after_header(tokens)
        if values is None:
            self.reject("text")
            return
        if len(values) != self.channels:
            self.reject("channels")
            return
        row = np.asarray(values)
        if not np.isfinite(row).all():
            self.reject("nonfinite")
            return
        self.deliver(self._stamp(arrival), self.retarget.convert(row[None])[0], arrival)

    def _stamp(self, arrival: float) -> float:
        n, self._n = self._n, self._n + 1
        if self._anchor is not None:
            t = self._anchor[0] + (n - self._anchor[1]) * self.frame_time
            if abs(arrival - t) <= ANCHOR_SLACK:
                return t
            self.counts["reanchored"] += 1
        self._anchor = (arrival, n)
        return arrival


def _numbers_after_header(tokens: list[str]) -> list[float] | None:
    """The values of a frame line past its header ("0 Avatar00 ..." or "Avatar00 ...");
    None where a word appears among the values."""
    number = is_number
    skip = 0
    if tokens and not number(tokens[0]):
        skip = 1
    elif len(tokens) > 1 and not number(tokens[1]):
        skip = 2
    rest = tokens[skip:]
    if not all(number(t) for t in rest):
        return None
    return [float(t) for t in rest]


def format_frame(row: np.ndarray, avatar: str | None = "Avatar00") -> bytes:
    """One motion row as a broadcast frame ("0 Avatar00 v1 v2 ... ||")."""
    head = f"0 {avatar} " if avatar else ""
    return (head + " ".join(f"{v:.6f}" for v in row) + " ||\n").encode()
