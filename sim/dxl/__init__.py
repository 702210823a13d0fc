"""The virtual Dynamixel chain: Protocol 2.0 XM430-W350 servos on a pseudo-terminal.

    chain = VirtualChain(range(1, 21))
    with VirtualBus(chain, baud=2_000_000) as bus:
        ...  # dynamixel_sdk.PortHandler(bus.path) talks to it

Files: protocol.py (constants), packet.py (CRC, stuffing, codec),
control_table.py + xm430_w350.json (the register map, the project's single
source of addresses), servo.py (one servo's behaviour), chain.py (instruction
dispatch), faults.py (fault injection), wire.py (timing at the baud rate),
link.py (the pty), backend.py (MuJoCo-backed motors), __main__.py (a process).
"""

from sim.dxl.chain import VirtualChain
from sim.dxl.control_table import ControlTable, Reg, Register, load_control_table
from sim.dxl.faults import Fault, FaultKind, FaultPlan
from sim.dxl.link import VirtualBus

__all__ = [
    "ControlTable",
    "Fault",
    "FaultKind",
    "FaultPlan",
    "Reg",
    "Register",
    "VirtualBus",
    "VirtualChain",
    "load_control_table",
]
