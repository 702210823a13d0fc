"""`reactor bus monitor`'s readings: the joint state and every servo's hardware error
status at a steady rate, read-only (nothing is written, nothing moves)."""

from __future__ import annotations

import time
from collections.abc import Iterator

from controller.bus.driver import BusState, DynamixelBus


def readings(bus: DynamixelBus, rate: float, count: int = 0) -> Iterator[tuple[BusState, dict[int, int]]]:
    """(state, {id: hardware error byte}) `rate` times a second; `count` of them (0: until
    the caller stops)."""
    k = 0
    while count <= 0 or k < count:
        t0 = time.monotonic()
        state = bus.read_state(stop_on_alert=False)
        yield state, bus.read_hardware_errors()
        k += 1
        if count <= 0 or k < count:
            time.sleep(max(0.0, 1.0 / rate - (time.monotonic() - t0)))
