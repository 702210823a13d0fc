"""Fault injection for the virtual chain: scripted from tests or from the CLI.

Reply faults act on the next `count` status packets of one servo (None = until
cleared): `drop` sends nothing, `corrupt` sends the packet with its CRC bytes
inverted, `delay` sends it `seconds` late. `offline` makes a servo deaf and
mute. Hardware faults (`overload`, `overheat`) go to the servo itself: they set
Hardware Error Status and, per the Shutdown mask, drop torque.

Text form (``reactor bus emulate --fault``): ``drop:ID[:COUNT]``,
``corrupt:ID[:COUNT]``, ``delay:ID:SECONDS[:COUNT]``, ``offline:ID``,
``overload:ID``, ``overheat:ID``.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from enum import StrEnum

from sim.errors import SimError


class FaultKind(StrEnum):
    DROP = "drop"
    CORRUPT = "corrupt"
    DELAY = "delay"
    OFFLINE = "offline"
    OVERLOAD = "overload"
    OVERHEAT = "overheat"


@dataclass(frozen=True)
class Fault:
    kind: FaultKind
    id: int
    count: int | None = 1  # replies affected; None = every reply until cleared
    seconds: float = 0.0  # DELAY only

    @classmethod
    def parse(cls, text: str) -> Fault:
        """Parse the text form, e.g. 'delay:3:0.05:2'."""
        parts = text.strip().split(":")
        try:
            kind = FaultKind(parts[0])
        except ValueError:
            raise SimError(
                f"fault {text!r}: unknown kind {parts[0]!r}; kinds are: {[k.value for k in FaultKind]}"
            ) from None
        try:
            dxl_id = int(parts[1])
            if kind is FaultKind.DELAY:
                seconds = float(parts[2])
                count = int(parts[3]) if len(parts) > 3 else 1
                return cls(kind, dxl_id, count, seconds)
            if kind in (FaultKind.DROP, FaultKind.CORRUPT):
                return cls(kind, dxl_id, int(parts[2]) if len(parts) > 2 else 1)
            return cls(kind, dxl_id, None)
        except (IndexError, ValueError):
            raise SimError(
                f"fault {text!r}: expected drop:ID[:COUNT], corrupt:ID[:COUNT], "
                "delay:ID:SECONDS[:COUNT], offline:ID, overload:ID or overheat:ID"
            ) from None


@dataclass(frozen=True)
class ReplyAction:
    """What happens to one status packet."""

    send: bool = True
    corrupt: bool = False
    delay: float = 0.0  # [s] on top of the wire time


class FaultPlan:
    """Thread-safe queue of reply faults; hardware faults are forwarded to the chain."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._pending: dict[int, list[list]] = {}  # id -> [[kind, remaining, seconds], ...]
        self.offline: set[int] = set()
        self.log: list[tuple[int, FaultKind]] = []  # (id, kind) per reply a fault touched

    def add(self, fault: Fault) -> None:
        with self._lock:
            if fault.kind is FaultKind.OFFLINE:
                self.offline.add(fault.id)
            elif fault.kind in (FaultKind.DROP, FaultKind.CORRUPT, FaultKind.DELAY):
                self._pending.setdefault(fault.id, []).append([fault.kind, fault.count, fault.seconds])
            else:
                raise SimError(f"fault {fault.kind}: a hardware fault goes to VirtualChain.inject")

    def drop(self, dxl_id: int, count: int | None = 1) -> None:
        self.add(Fault(FaultKind.DROP, dxl_id, count))

    def corrupt(self, dxl_id: int, count: int | None = 1) -> None:
        self.add(Fault(FaultKind.CORRUPT, dxl_id, count))

    def delay(self, dxl_id: int, seconds: float, count: int | None = 1) -> None:
        self.add(Fault(FaultKind.DELAY, dxl_id, count, seconds))

    def set_offline(self, dxl_id: int, offline: bool = True) -> None:
        with self._lock:
            (self.offline.add if offline else self.offline.discard)(dxl_id)

    def clear(self) -> None:
        with self._lock:
            self._pending.clear()
            self.offline.clear()

    def is_offline(self, dxl_id: int) -> bool:
        return dxl_id in self.offline

    def next_reply(self, dxl_id: int) -> ReplyAction:
        """Consume the first pending fault of this servo for one status packet."""
        with self._lock:
            queue = self._pending.get(dxl_id)
            if not queue:
                return ReplyAction()
            entry = queue[0]
            kind, remaining, seconds = entry
            if remaining is not None:
                entry[1] = remaining - 1
                if entry[1] <= 0:
                    queue.pop(0)
            self.log.append((dxl_id, kind))
        if kind is FaultKind.DROP:
            return ReplyAction(send=False)
        if kind is FaultKind.CORRUPT:
            return ReplyAction(corrupt=True)
        return ReplyAction(delay=seconds)
