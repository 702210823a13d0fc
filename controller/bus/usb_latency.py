"""The USB serial adapter's latency timer, and the control rate it allows.

An FTDI-based adapter (U2D2, USB2AX clones) holds received bytes until 62 have piled up
or its latency timer runs out (16 ms by default): the last status packets of every read
wait that long, so a read cycle takes at least the timer plus the wire time. Linux shows
the timer at /sys/bus/usb-serial/devices/<tty>/latency_timer; 1 ms is what ROBOTIS
recommends. `check` reads it, says how fast the bus can then cycle, and how to fix it.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple

SYSFS_USB_SERIAL = Path("/sys/bus/usb-serial/devices")
GOOD_MS = 1  # [ms] the timer ROBOTIS recommends


class LatencyCheck(NamedTuple):
    tty: str  # ttyUSB0
    timer_ms: int | None  # None: no such setting (a pty, a native UART, a CDC-ACM adapter)
    reachable_hz: float | None  # the most read cycles per second the timer allows
    warning: str | None  # the problem and its fix, when the timer is above GOOD_MS


def latency_timer_ms(port: str, sysfs: Path | None = None) -> int | None:
    """The latency timer [ms] of the USB serial adapter behind `port` (links followed:
    /dev/serial/by-id/... works), None when it has none."""
    sysfs = SYSFS_USB_SERIAL if sysfs is None else sysfs
    tty = Path(os.path.realpath(port)).name
    try:
        return int((sysfs / tty / "latency_timer").read_text().strip())
    except (OSError, ValueError):
        return None


def check(port: str, wire_ms: float, sysfs: Path | None = None) -> LatencyCheck:
    """The timer of `port`'s adapter, the cycle rate it allows for a cycle whose bytes take
    `wire_ms` [ms] on the wire, and a warning with the fix when it is too long."""
    sysfs = SYSFS_USB_SERIAL if sysfs is None else sysfs
    tty = Path(os.path.realpath(port)).name
    timer = latency_timer_ms(port, sysfs)
    if timer is None:
        return LatencyCheck(tty, None, None, None)
    reachable = 1e3 / (timer + wire_ms)
    warning = None
    if timer > GOOD_MS:
        path = sysfs / tty / "latency_timer"
        warning = (f"{port}: the USB adapter's latency timer is {timer} ms, so a read cycle takes at least "
                   f"{timer + wire_ms:.1f} ms: at most {reachable:.0f} Hz. Set it to {GOOD_MS} ms: "
                   f"echo {GOOD_MS} | sudo tee {path} (until unplugged), or for good a udev rule "
                   f'ACTION=="add", SUBSYSTEM=="usb-serial", DRIVER=="ftdi_sio", ATTR{{latency_timer}}="{GOOD_MS}" '
                   f"in /etc/udev/rules.d/99-dynamixel.rules")
    return LatencyCheck(tty, timer, round(reachable, 1), warning)
