"""What the bus driver and the virtual servo chain both know about Dynamixel Protocol 2.0.

Neither side owns it: the driver (controller/bus/) and the emulator (sim/dxl/) import
it, and so do the robot descriptions (retarget/robots/, for their servo tables); it
imports nothing from the project but the error root in marrs.

Files: protocol.py (the wire's constants and the id-list syntax), packet.py (CRC-16,
byte stuffing, packet codec), control_table.py + xm430_w350.json (the register map,
the project's single source of register addresses), servo_table.py (which servo
drives which joint, validated once), errors.py.
"""

from dynamixel.control_table import ControlTable, Reg, Register, known_models, load_control_table
from dynamixel.errors import DynamixelError
from dynamixel.servo_table import ServoRecord, ServoTable, read_servo_table

__all__ = [
    "ControlTable",
    "DynamixelError",
    "Reg",
    "Register",
    "ServoRecord",
    "ServoTable",
    "known_models",
    "load_control_table",
    "read_servo_table",
]
