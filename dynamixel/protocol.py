"""Dynamixel Protocol 2.0 constants: the one place the wire's numbers live.

Source: ROBOTIS e-manual, "Protocol 2.0" (instruction packet, status packet,
error byte) and the X-series "Hardware Error Status" register.
"""

from __future__ import annotations

from enum import IntEnum, IntFlag

from dynamixel.errors import DynamixelError

HEADER = bytes((0xFF, 0xFF, 0xFD, 0x00))  # FF FF FD + reserved 00
STUFF_PATTERN = bytes((0xFF, 0xFF, 0xFD))  # followed by FD on the wire when it occurs in data
STUFF_BYTE = 0xFD
BROADCAST_ID = 0xFE
MAX_ID = 252
CRC_POLY = 0x8005  # CRC-16/BUYPASS: init 0, MSB first, no reflection, no final XOR
BITS_PER_BYTE = 10  # 8N1: start + 8 data + stop

CRC_SIZE = 2  # [bytes], little-endian, last in the packet
# LEN counts everything after itself: INST (+ ERROR in a status packet) + params + CRC.
INSTRUCTION_LENGTH_EXTRA = 1 + CRC_SIZE
STATUS_LENGTH_EXTRA = 2 + CRC_SIZE
# Bytes around the parameters: header(4) + id(1) + len(2) + the LEN extras.
INSTRUCTION_OVERHEAD = len(HEADER) + 3 + INSTRUCTION_LENGTH_EXTRA  # 10
STATUS_OVERHEAD = len(HEADER) + 3 + STATUS_LENGTH_EXTRA  # 11: a status packet adds the error byte


class Instruction(IntEnum):
    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    FACTORY_RESET = 0x06
    REBOOT = 0x08
    CLEAR = 0x10
    STATUS = 0x55
    SYNC_READ = 0x82
    SYNC_WRITE = 0x83
    FAST_SYNC_READ = 0x8A
    BULK_READ = 0x92
    BULK_WRITE = 0x93
    FAST_BULK_READ = 0x9A


class StatusError(IntEnum):
    """Error number: bits 0..6 of a status packet's error byte."""

    NONE = 0
    RESULT_FAIL = 1
    INSTRUCTION = 2
    CRC = 3
    DATA_RANGE = 4
    DATA_LENGTH = 5
    DATA_LIMIT = 6
    ACCESS = 7


ALERT_BIT = 0x80  # bit 7 of the error byte: read Hardware Error Status
ERROR_NUMBER_MASK = 0x7F  # bits 0..6 of the error byte: a StatusError


class HardwareError(IntFlag):
    """Bits of Hardware Error Status (and of the Shutdown mask)."""

    INPUT_VOLTAGE = 0x01
    OVERHEATING = 0x04
    MOTOR_ENCODER = 0x08
    ELECTRICAL_SHOCK = 0x10
    OVERLOAD = 0x20


def describe_hardware_error(bits: int) -> str:
    """'overheating, overload' for the set bits of a Hardware Error Status value."""
    names = [f.name.lower().replace("_", " ") for f in HardwareError if bits & f]
    return ", ".join(names) if names else "none"


def describe_status_error(error_byte: int) -> str:
    """'data limit' (+ ' + alert') for a status packet's error byte."""
    number = error_byte & ERROR_NUMBER_MASK
    try:
        text = StatusError(number).name.lower().replace("_", " ")
    except ValueError:
        text = f"unknown error {number}"
    if error_byte & ALERT_BIT:
        text += " + alert (hardware error status set)"
    return text


def ids_from_text(text: str) -> list[int]:
    """'1-20' or '1,2,5-7' -> ids."""
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        try:
            if "-" in part:
                a, b = (int(x) for x in part.split("-", 1))
                out.extend(range(a, b + 1))
            else:
                out.append(int(part))
        except ValueError:
            raise DynamixelError(f"servo ids {text!r}: expected e.g. '1-20' or '1,2,5-7'") from None
    bad = [i for i in out if not 0 <= i <= MAX_ID]
    if bad:
        raise DynamixelError(f"servo ids {text!r}: {bad} outside 0..{MAX_ID}")
    return out
