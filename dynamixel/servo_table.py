"""A robot's servo table: which Dynamixel drives which joint, and how.

joint angle [rad] = direction * servo shaft angle + zero_offset, where the shaft
angle is 0 at the centre tick. `lower`/`upper` are the joint limits [rad], from
the robot's MJCF joint ranges. The robot descriptions keep theirs in
retarget/robots/<robot>/servos.json; `read_servo_table` reads and validates one,
and the bus driver and the virtual chain take the result as it is.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from dynamixel.control_table import load_control_table
from dynamixel.errors import DynamixelError
from dynamixel.protocol import MAX_ID


@dataclass(frozen=True)
class ServoRecord:
    joint: str
    id: int
    model: str
    direction: int  # +1 | -1
    zero_offset: float  # [rad]
    lower: float  # [rad] joint limit
    upper: float  # [rad] joint limit

    @property
    def label(self) -> str:
        """'servo 3 (r_sho_roll)': how errors name a servo."""
        return f"servo {self.id} ({self.joint})"


class ServoTable:
    """Validated, ordered servo records (the order is the robot's joint order)."""

    def __init__(self, records: Iterable[ServoRecord]):
        self.records: tuple[ServoRecord, ...] = tuple(records)
        self._validate()
        self.ids = tuple(r.id for r in self.records)
        self.joints = tuple(r.joint for r in self.records)
        self._by_id = {r.id: r for r in self.records}

    def _validate(self) -> None:
        if not self.records:
            raise DynamixelError("servo table is empty; expected at least one servo")
        seen: dict[int, str] = {}
        joints: set[str] = set()
        for r in self.records:
            if not isinstance(r.id, int) or isinstance(r.id, bool) or not 0 <= r.id <= MAX_ID:
                raise DynamixelError(f"joint {r.joint!r}: servo id {r.id!r} is not an integer in 0..{MAX_ID}")
            if r.id in seen:
                raise DynamixelError(f"duplicate servo id {r.id}: joints {seen[r.id]!r} and {r.joint!r}")
            seen[r.id] = r.joint
            if r.joint in joints:
                raise DynamixelError(f"joint {r.joint!r} appears twice in the servo table")
            joints.add(r.joint)
            load_control_table(r.model)  # unknown model -> DynamixelError listing the known ones
            if isinstance(r.direction, bool) or r.direction not in (1, -1):
                raise DynamixelError(f"{r.label}: direction {r.direction!r} must be +1 or -1")
            for name in ("zero_offset", "lower", "upper"):
                v = getattr(r, name)
                if not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise DynamixelError(f"{r.label}: {name} {v!r} must be a finite number [rad]")
            if not r.lower < r.upper:
                raise DynamixelError(f"{r.label}: joint limits [{r.lower}, {r.upper}] rad are empty")

    def __len__(self) -> int:
        return len(self.records)

    def __iter__(self):
        return iter(self.records)

    def __getitem__(self, i: int) -> ServoRecord:
        return self.records[i]

    def by_id(self, dxl_id: int) -> ServoRecord:
        try:
            return self._by_id[dxl_id]
        except KeyError:
            raise DynamixelError(f"no servo id {dxl_id} in the table; ids are {list(self.ids)}") from None

    def label(self, dxl_id: int) -> str:
        r = self._by_id.get(dxl_id)
        return r.label if r else f"servo {dxl_id}"


_FIELDS = ("joint", "id", "model", "direction", "zero_offset")


def read_servo_table(path: Path | str, joint_names: Sequence[str], joint_limits) -> ServoTable:
    """A robot's servos.json ({"servos": [{joint, id, model, direction, zero_offset}, ...]})
    -> its ServoTable in the robot's joint order, each record with its joint's limits
    (`joint_limits[k]` = (lower, upper) [rad] of `joint_names[k]`). Errors name the file."""
    path = Path(path)
    names = list(joint_names)
    try:
        raw = json.loads(path.read_text())["servos"]
        records = []
        for s in raw:
            missing = [f for f in _FIELDS if f not in s]
            if missing:
                raise DynamixelError(f"servo entry {s!r} lacks {missing}; each needs {list(_FIELDS)}")
            if s["joint"] not in names:
                raise DynamixelError(f"servo id {s['id']} drives unknown joint {s['joint']!r}; "
                                     f"joints are: {', '.join(names)}")
            lower, upper = joint_limits[names.index(s["joint"])]
            records.append(ServoRecord(str(s["joint"]), s["id"], str(s["model"]), s["direction"],
                                       s["zero_offset"], float(lower), float(upper)))
        order = {j: i for i, j in enumerate(names)}
        return ServoTable(sorted(records, key=lambda r: order[r.joint]))
    except DynamixelError as e:
        raise DynamixelError(f"{path}: {e}") from None
    except (OSError, KeyError, TypeError, ValueError, json.JSONDecodeError) as e:
        raise DynamixelError(f"{path}: malformed servo table ({type(e).__name__}: {e})") from None


def demo_table(ids=range(1, 5), lower: float = -1.5, upper: float = 1.5) -> ServoTable:
    """A small XM430-W350 table: joints j<id>, alternating direction, small zero offsets."""
    return ServoTable(ServoRecord(f"j{i}", i, "XM430-W350", 1 if i % 2 else -1, 0.01 * (i % 3), lower, upper)
                      for i in ids)
