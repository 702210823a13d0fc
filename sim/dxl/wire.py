"""Wire timing: how long bytes take on a half-duplex serial bus at a baud rate.

A pseudo-terminal moves bytes instantly; a real bus carries 10 bits per byte
(8N1). The model keeps one "bus free at" clock: an instruction occupies the
bus from when its first byte arrived (or the bus came free) for its length in
byte times; each status packet follows after the servo's return delay and is
released to the host only when its last byte would have arrived.
"""

from __future__ import annotations

import time

from dynamixel.protocol import BITS_PER_BYTE


def byte_time(baud: int) -> float:
    """[s] per byte on the wire."""
    return BITS_PER_BYTE / baud


SPIN_S = 0.0  # [s] busy-wait this last stretch (0: sleep only; costs CPU, buys ~0.05 ms precision)


def wait_until(deadline: float, spin: float | None = None) -> None:
    """Sleep until `deadline` (time.perf_counter() seconds); time.sleep overshoots by
    ~0.05-0.1 ms, which a shared CPU affords better than a spinning core."""
    spin = SPIN_S if spin is None else spin
    while True:
        left = deadline - time.perf_counter()
        if left <= 0:
            return
        if left > spin:
            time.sleep(left - spin)


class WireClock:
    """The bus's timeline, in time.perf_counter() seconds; None baud = no timing."""

    def __init__(self, baud: int | None):
        self.baud = baud
        self.byte_time = byte_time(baud) if baud else 0.0
        self.free_at = 0.0
        self.busy = 0.0  # [s] the bus has carried bytes, for utilisation figures

    def instruction(self, first_byte_at: float, n_bytes: int) -> float:
        """The instruction's bytes on the wire; returns when its last byte lands."""
        start = max(first_byte_at, self.free_at)
        self.free_at = start + n_bytes * self.byte_time
        self.busy += n_bytes * self.byte_time
        return self.free_at

    def status(self, delay: float, n_bytes: int) -> float:
        """A status packet after `delay` [s] of silence; returns when its last byte lands."""
        start = max(self.free_at + delay, time.perf_counter() if not self.baud else 0.0)
        self.free_at = start + n_bytes * self.byte_time
        self.busy += n_bytes * self.byte_time
        return self.free_at
