"""The virtual chain on a pseudo-terminal: the SDK opens `path` like a USB adapter.

One thread reads instruction bytes from the pty master, decodes packets, lets
the chain answer, and writes the status packets back, holding each until the
wire model says its last byte would have arrived (`baud=None`: no wire timing,
only injected delays). `unplug()` closes the pty mid-run, as a pulled cable.
"""

from __future__ import annotations

import os
import select
import threading
import time
import tty

from dynamixel.packet import PacketDecoder, prepare_crc
from sim.dxl.chain import VirtualChain
from sim.dxl.wire import WireClock, wait_until
from sim.errors import SimError

SUPPORTED_BAUDS = (9600, 57600, 115200, 1_000_000, 2_000_000, 3_000_000, 4_000_000)


class VirtualBus:
    """Serve `chain` on a fresh pty until `close()`; use as a context manager."""

    def __init__(self, chain: VirtualChain, baud: int | None = None, idle_tick: float = 0.01,
                 batch_s: float = 0.0):
        if baud is not None and baud not in SUPPORTED_BAUDS:
            raise SimError(f"baud {baud} not modelled; choose one of {SUPPORTED_BAUDS} or None")
        self.chain = chain
        prepare_crc()  # before the first packet, which it would otherwise delay
        self.wire = WireClock(baud)
        self.idle_tick = idle_tick  # [s] physics keeps stepping this often while the bus is quiet
        # [s] least time between two writes to the host: replies due meanwhile go out together,
        # late by at most this, never early (fewer wake-ups on a busy CPU)
        self.batch_s = batch_s
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no line discipline, before anyone opens it
        self.path = os.ttyname(self._slave)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name=f"virtual-dxl {self.path}", daemon=True)
        self.decoder = PacketDecoder()
        self.error: BaseException | None = None
        self.bytes_in = 0
        self.bytes_out = 0

    @property
    def baud(self) -> int | None:
        return self.wire.baud

    def start(self) -> VirtualBus:
        self._thread.start()
        return self

    def __enter__(self) -> VirtualBus:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self._close_fds()

    def unplug(self) -> None:
        """Pull the cable: the host's next read or write fails with an I/O error."""
        self._stop.set()
        self._close_fds()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)

    def _close_fds(self) -> None:
        for name in ("_master", "_slave"):
            fd = getattr(self, name)
            if fd is not None:
                setattr(self, name, None)
                try:
                    os.close(fd)
                except OSError:
                    pass

    def _serve(self) -> None:
        try:
            while not self._stop.is_set():
                fd = self._master
                if fd is None:
                    return
                ready, _, _ = select.select([fd], [], [], self.idle_tick)
                now = time.perf_counter()
                if not ready:
                    self.chain.update(now)
                    continue
                try:
                    chunk = os.read(fd, 4096)
                except OSError:
                    return  # unplugged
                if not chunk:
                    return
                self.bytes_in += len(chunk)
                first_at = now
                for packet in self.decoder.feed(chunk):
                    landed = self.wire.instruction(first_at, len(packet.raw))
                    if self.wire.baud:
                        wait_until(landed)  # the servos act when the last byte is in
                    self._send_all(self.chain.handle(packet, time.perf_counter()))
        except BaseException as e:  # noqa: BLE001 - kept for the test that owns the bus
            self.error = e
            raise

    def _send_all(self, replies) -> None:
        """Write each status packet when its last byte would have arrived; packets that
        are already due go out together in one write (fewer wake-ups when running late)."""
        pending = bytearray()
        last = -1.0
        for data, due in self._packets(replies):
            if due > time.perf_counter():
                if pending:
                    self._write(pending)
                    pending = bytearray()
                    last = time.perf_counter()
                wait_until(max(due, last + self.batch_s))
            pending += data
        self._write(pending)

    def _packets(self, replies):
        """(bytes, when the last one lands) per status packet: the blocks of a
        FAST_SYNC_READ packet (Reply.more) joined, due with its last block. A block held
        up by an injected delay splits it there: what came before it goes out first, as
        on a wire that stalls mid-packet. A packet cut short ends where its blocks end."""
        parts: list[bytes] = []
        due = 0.0
        for reply in replies:
            if parts and reply.delay > 0:
                yield b"".join(parts), due
                parts = []
            if self.wire.baud:
                d = self.wire.status(reply.delay, len(reply.data))
            else:
                d = time.perf_counter() + reply.delay if reply.delay > 0 else 0.0
            due = max(due, d) if parts else d
            parts.append(reply.data)
            if not reply.more:
                yield b"".join(parts), due
                parts = []
        if parts:
            yield b"".join(parts), due

    def _write(self, data: bytes | bytearray) -> None:
        fd = self._master
        if fd is None or not data:
            return
        try:
            os.write(fd, data)
            self.bytes_out += len(data)
        except OSError:
            self._stop.set()
