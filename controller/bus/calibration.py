"""Zero offsets measured on the robot, kept per robot outside the repository.

A servo's joint angle is direction * shaft angle + zero_offset (dynamixel/servo_table.py).
The offsets shipped in retarget/robots/<robot>/servos.json are the design's; a real robot's
horns sit a little off. `measure` reads the robot held in its zero pose (every joint at
0 rad) with torque off, and gives each servo the offset that makes its present reading
0 rad; `save` writes them to calibration_path(robot), `load` reads them back and `apply`
puts them into a servo table (the dynamixel sink of `reactor run` does when the file
exists). The folder: $REACTOR_CONFIG_DIR, else $XDG_CONFIG_HOME/reactor, else
~/.config/reactor; the file: calibration/<robot>.json.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from pathlib import Path

import numpy as np

from controller.bus.errors import BusConfigError
from dynamixel.servo_table import ServoTable

FORMAT = "reactor-servo-calibration"


def config_dir() -> Path:
    if os.environ.get("REACTOR_CONFIG_DIR"):
        return Path(os.environ["REACTOR_CONFIG_DIR"])
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "reactor"


def calibration_path(robot: str) -> Path:
    return config_dir() / "calibration" / f"{robot}.json"


def measure(bus, readings: int = 10) -> dict[str, float]:
    """{joint: zero offset [rad]} that make the robot's present pose read 0 rad, from the
    mean of `readings` reads (read-only: nothing is written to the servos)."""
    pos = np.mean([bus.read_state(stop_on_alert=False).position for _ in range(readings)], axis=0)
    return {r.joint: float(r.zero_offset - pos[k]) for k, r in enumerate(bus.table)}


def save(robot: str, offsets: dict[str, float], port: str, path: Path | None = None) -> Path:
    path = path or calibration_path(robot)
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {"format": FORMAT, "robot": robot, "port": port, "measured": time.strftime("%Y-%m-%dT%H:%M:%S"),
           "zero_offset_rad": {j: round(v, 6) for j, v in offsets.items()}}
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n")
    os.replace(tmp, path)  # never a half-written calibration
    return path


def load(robot: str, path: Path | None = None) -> dict[str, float] | None:
    """The stored offsets of `robot`, None when none were stored; errors name the file."""
    path = path or calibration_path(robot)
    if not path.exists():
        return None
    try:
        doc = json.loads(path.read_text())
        if doc.get("format") != FORMAT or doc.get("robot") != robot:
            raise ValueError(f"not a {FORMAT} file for robot {robot!r}")
        offsets = {str(j): float(v) for j, v in doc["zero_offset_rad"].items()}
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
        raise BusConfigError(f"{path}: unreadable calibration ({e}); measure again with "
                             f"`reactor bus calibrate --robot {robot}`, or delete it") from None
    bad = {j: v for j, v in offsets.items() if not (math.isfinite(v) and abs(v) <= math.pi)}
    if bad:
        raise BusConfigError(f"{path}: zero offsets {bad} are not finite angles within +-pi rad")
    return offsets


def apply(table: ServoTable, offsets: dict[str, float], source: str = "calibration") -> ServoTable:
    """`table` with the offsets of the joints named in `offsets` replaced."""
    unknown = sorted(set(offsets) - set(table.joints))
    if unknown:
        raise BusConfigError(f"{source}: joints {unknown} are not in the servo table; joints are "
                             f"{list(table.joints)}")
    return ServoTable(dataclasses.replace(r, zero_offset=offsets.get(r.joint, r.zero_offset)) for r in table)
