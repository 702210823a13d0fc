"""The robot's servo table: which Dynamixel drives which joint, and how.

joint angle [rad] = direction * servo shaft angle + zero_offset, where the
shaft angle is 0 at the centre tick (the same convention as
retarget/robots/<robot>/servos.json). `lower`/`upper` are the joint limits
[rad], from the robot's MJCF joint ranges.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from controller.bus.control_table import control_table_for
from controller.bus.errors import BusConfigError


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
            raise BusConfigError("servo table is empty; expected at least one servo")
        seen: dict[int, str] = {}
        joints: set[str] = set()
        for r in self.records:
            if not isinstance(r.id, int) or not 0 <= r.id <= 252:
                raise BusConfigError(f"joint {r.joint!r}: servo id {r.id!r} is not an integer in 0..252")
            if r.id in seen:
                raise BusConfigError(f"duplicate servo id {r.id}: joints {seen[r.id]!r} and {r.joint!r}")
            seen[r.id] = r.joint
            if r.joint in joints:
                raise BusConfigError(f"joint {r.joint!r} appears twice in the servo table")
            joints.add(r.joint)
            control_table_for(r.model)  # unknown model -> BusConfigError listing the known ones
            if r.direction not in (1, -1):
                raise BusConfigError(f"{r.label}: direction {r.direction!r} must be +1 or -1")
            for name in ("zero_offset", "lower", "upper"):
                v = getattr(r, name)
                if not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise BusConfigError(f"{r.label}: {name} {v!r} must be a finite number [rad]")
            if not r.lower < r.upper:
                raise BusConfigError(f"{r.label}: joint limits [{r.lower}, {r.upper}] rad are empty")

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
            raise BusConfigError(f"no servo id {dxl_id} in the table; ids are {list(self.ids)}") from None

    def label(self, dxl_id: int) -> str:
        r = self._by_id.get(dxl_id)
        return r.label if r else f"servo {dxl_id}"

    @classmethod
    def from_robot(cls, robot) -> ServoTable:
        """From a robot description: `.joint_names`, `.joint_limits` (n, 2) [rad] and
        `.servos` (records with joint, id, model, direction, zero_offset)."""
        names: Sequence[str] = list(robot.joint_names)
        limits = robot.joint_limits
        if not robot.servos:
            raise BusConfigError(f"robot {getattr(robot, 'name', '?')!r} has no servo table")
        records = []
        for s in robot.servos:
            if s.joint not in names:
                raise BusConfigError(f"servo id {s.id}: joint {s.joint!r} is not a robot joint; joints are: {names}")
            k = names.index(s.joint)
            records.append(ServoRecord(s.joint, int(s.id), str(s.model), int(s.direction), float(s.zero_offset),
                                       float(limits[k][0]), float(limits[k][1])))
        order = {j: i for i, j in enumerate(names)}
        records.sort(key=lambda r: order[r.joint])
        return cls(records)


def load_servo_table(robot_name: str) -> ServoTable:
    """The servo table of a robot in retarget/robots/ (e.g. 'op3')."""
    from retarget.robots import load_robot

    return ServoTable.from_robot(load_robot(robot_name))
