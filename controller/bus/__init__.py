"""Dynamixel bus driver over dynamixel-sdk (Protocol 2.0).

driver.py (DynamixelBus, scan_port), port.py (the thread that owns the port),
conversion.py (radians <-> ticks), safety.py (step cap, error budget, signals),
errors.py, bench.py (`reactor bus bench`, the virtual chain in a child process),
usb_latency.py (the adapter's latency timer and the rate it allows), calibration.py
(zero offsets measured per robot, `reactor bus calibrate`), wire.py (goal velocity and
acceleration measured at the chain). The protocol constants, control tables and servo
tables come from the top-level `dynamixel` package; nothing here imports sim/ (a driver
on an in-process virtual chain is controller/virtual_robot.py).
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

__all__ = [
    "BusConfigError",
    "BusError",
    "BusState",
    "CommunicationError",
    "DynamixelBus",
    "HardwareFaultError",
    "PortLostError",
    "SafeStopError",
    "ServoStatusError",
]
