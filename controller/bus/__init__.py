"""Dynamixel bus driver over dynamixel-sdk (Protocol 2.0).

driver.py (DynamixelBus, scan_port), port.py (the thread that owns the port),
servo_table.py (which servo drives which joint), conversion.py (radians <->
ticks), safety.py (step cap, error budget, signals), control_table.py
(register map, read from sim/dxl/xm430_w350.json), errors.py, bench.py
(`reactor bus bench`), testing.py (a driver on a virtual chain in one call).
Usage and fault behaviour: docs/bus.md.
"""

from controller.bus.driver import BusState, DynamixelBus
from controller.bus.errors import (
    BusConfigError,
    BusError,
    CommunicationError,
    HardwareFaultError,
    PortLostError,
    SafeStopError,
    ServoStatusError,
)
from controller.bus.servo_table import ServoRecord, ServoTable, load_servo_table

__all__ = [
    "BusConfigError",
    "BusError",
    "BusState",
    "CommunicationError",
    "DynamixelBus",
    "HardwareFaultError",
    "PortLostError",
    "SafeStopError",
    "ServoRecord",
    "ServoStatusError",
    "ServoTable",
    "load_servo_table",
]
