"""The network stream: actor frames as UDP datagrams (controller/sources/frame.py).

A receiver thread reads datagrams, stamps each with its arrival time, validates and
sequences it, and queues the frames; `poll` hands them to the loop. Every datagram is
either accepted (counted by kind) or rejected (counted by reason); a datagram that makes
the decoder or sequencer fail in a way they do not name is rejected as "internal" (its
first error kept in the stats), and the receiver goes on. Should the thread fail anyway,
`fault` says why and the loop stops the session safely. Binds to 127.0.0.1 unless told
otherwise.
"""

from __future__ import annotations

import threading
import time
from collections import Counter, deque

from controller.errors import ControllerError
from controller.sources.frame import MAX_DATAGRAM, BadPacket, decode
from controller.sources.receiver import bind_udp, start_receiver, take_frames
from controller.sources.sequencer import ActorFrame, Sequencer


def receive_datagrams(source, on_datagram) -> None:
    """The receiver loop of a UDP source: each datagram to `on_datagram(data, arrival)`
    until the source's stop flag is set; a socket error before then is raised (a fault)."""
    while not source._stop.is_set():
        try:
            data = source.sock.recv(MAX_DATAGRAM)
        except TimeoutError:
            continue
        except OSError:
            if source._stop.is_set():
                break
            raise
        on_datagram(data, source._now())


def parse_address(text: str, default_host: str = "127.0.0.1") -> tuple[str, int]:
    """'HOST:PORT', ':PORT' or 'PORT' -> (host, port)."""
    host, _, port = text.rpartition(":")
    try:
        p = int(port)
    except ValueError:
        raise ControllerError(f"address {text!r}: the port must be a number (HOST:PORT)") from None
    if not 0 <= p <= 65535:
        raise ControllerError(f"address {text!r}: port {p} outside 0..65535")
    return host or default_host, p


class UdpSource:
    def __init__(self, host: str = "127.0.0.1", port: int = 9000, sequencer: Sequencer | None = None,
                 clock=None):
        self.sequencer = sequencer or Sequencer()
        self.rejected: Counter[str] = Counter()
        self.accepted: Counter[str] = Counter()
        self.first_internal: str | None = None  # the first unnamed decoder/sequencer failure
        self.fault: str | None = None  # set if the receiver thread itself dies
        self.ended = False
        self.estop_requested = False
        self.name = f"udp://{host}:{port}"
        self._now = clock.now if clock is not None else time.perf_counter
        self._frames: deque[ActorFrame] = deque()
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self.sock = bind_udp(host, port, self.name)
        self.address = self.sock.getsockname()
        self._thread = start_receiver(self, lambda: receive_datagrams(self, self.handle), "udp")

    def handle(self, data: bytes, arrival: float) -> None:
        """One datagram: accepted (frames queued, commands latched) or counted as rejected."""
        try:
            pkt = decode(data)
        except BadPacket as e:
            self.rejected[e.reason] += 1
            return
        except Exception as e:  # noqa: BLE001 - a decoder bug must not end the stream
            self._internal(e)
            return
        with self._cond:
            if pkt.kind == "estop":
                self.estop_requested = True
            elif pkt.kind == "end":
                self.ended = True
            else:
                try:
                    self._frames.extend(self.sequencer.accept(pkt, arrival))
                except Exception as e:  # noqa: BLE001
                    self._internal(e)
                    return
            self.accepted[pkt.kind] += 1
            self._cond.notify_all()

    def _internal(self, e: Exception) -> None:
        self.rejected["internal"] += 1
        self.first_internal = self.first_internal or f"{type(e).__name__}: {e}"[:300]

    def poll(self, timeout: float) -> list[ActorFrame]:
        """Every frame queued by now; waits up to `timeout` [s] for one when none is."""
        return take_frames(self, timeout)

    def stats(self) -> dict:
        out = {"source": self.name, **dict(self.sequencer.counts), "accepted": dict(self.accepted),
               "rejected": dict(self.rejected), "rejected_total": sum(self.rejected.values()),
               "receiver_alive": self._thread.is_alive() or self._stop.is_set(), "fault": self.fault}
        if self.first_internal:
            out["first_internal_error"] = self.first_internal
        return out

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self.sock.close()
