"""A driver wired to a virtual chain in one call, for tests, demos and the CLI. It lives
outside controller/bus/, which runs on a robot without the simulator.

    with virtual_robot(table) as (chain, link, bus):
        bus.configure(); bus.torque_on(); bus.cycle(q)
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from controller.bus.driver import DynamixelBus
from dynamixel.servo_table import ServoTable
from sim.dxl import VirtualBus, VirtualChain


@contextmanager
def virtual_robot(table: ServoTable, baud: int | None = None, bus_baud: int = 2_000_000,
                  chain: VirtualChain | None = None, **bus_kwargs) -> Iterator[tuple[VirtualChain, VirtualBus,
                                                                                     DynamixelBus]]:
    """A VirtualChain with the table's ids on a pty (wire timing at `baud`, None = off)
    and an open DynamixelBus on it. Reply timeouts default to a 5 ms latency timer
    (about 12 ms per reply: a lost one costs little, a busy shared CPU does not trip it)."""
    chain = chain or VirtualChain(table.ids)
    bus_kwargs.setdefault("latency_ms", 5.0)
    with VirtualBus(chain, baud=baud) as link, DynamixelBus(link.path, bus_baud, table, **bus_kwargs) as bus:
        yield chain, link, bus
