"""The virtual Dynamixel chain: Protocol 2.0 XM430-W350 servos on a pseudo-terminal.

    chain = VirtualChain(range(1, 21))
    with VirtualBus(chain, baud=2_000_000) as bus:
        ...  # dynamixel_sdk.PortHandler(bus.path) talks to it

The protocol itself (constants, packet codec and CRC, the control tables) is in
the top-level `dynamixel` package, shared with the bus driver. Files here:
servo.py (one servo's behaviour), chain.py (instruction dispatch), faults.py
(fault injection), wire.py (timing at the baud rate), link.py (the pty),
backend.py (MuJoCo-backed motors), __main__.py (a process), remote.py (a chain in a
child process, driven from the parent: ChainProcess, RemoteChain).
"""

from sim.dxl.chain import VirtualChain
from sim.dxl.faults import Fault, FaultKind, FaultPlan
from sim.dxl.link import VirtualBus

__all__ = [
    "Fault",
    "FaultKind",
    "FaultPlan",
    "VirtualBus",
    "VirtualChain",
]
