"""A chain of virtual servos answering Protocol 2.0 instruction packets.

`VirtualChain.handle` takes one decoded instruction and yields the status
packets the chain puts on the wire, in order, each with its return delay and
any injected fault applied. It is lazy so that, like a real chain, the next
servo's answer is prepared while the previous one is on the wire. Wire timing
and the pty live in `link.py`.
"""

from __future__ import annotations

import threading
from collections import Counter
from collections.abc import Iterable, Iterator
from typing import NamedTuple

from dynamixel.control_table import register_names
from dynamixel.packet import Packet, crc16, encode_status, fast_status_block, fast_status_head
from dynamixel.protocol import BROADCAST_ID, HardwareError, Instruction, StatusError
from sim.dxl.backend import MotionBackend
from sim.dxl.faults import FaultPlan
from sim.dxl.servo import VirtualServo
from sim.errors import SimError

Reg = register_names()  # the Reg members, looked up quicker (see register_names)


class Reply(NamedTuple):
    """One status packet as it goes on the wire."""

    id: int
    data: bytes
    delay: float  # [s] before its first byte: return delay + injected delay
    more: bool = False  # the next reply goes on with this status packet (FAST_SYNC_READ blocks)


class VirtualChain:
    """Servos by id, the fault plan, and an optional motion backend. Thread-safe."""

    def __init__(
        self,
        ids: Iterable[int],
        positions: dict[int, int] | None = None,
        backend: MotionBackend | None = None,
        return_delay: int | None = None,
        fast_sync_read: bool = True,
    ):
        positions = positions or {}
        self.servos = {i: VirtualServo(i, position=positions.get(i)) for i in ids}
        if len(self.servos) == 0:
            raise SimError("a virtual chain needs at least one servo id")
        bad = [i for i in self.servos if not 0 <= i <= 252]
        if bad:
            raise SimError(f"servo ids must be 0..252, got {bad}")
        if return_delay is not None:
            for s in self.servos.values():
                s._set(Reg.RETURN_DELAY_TIME, return_delay)
        self.faults = FaultPlan()
        self.backend = backend
        for s in self.servos.values():
            s.backed = backend is not None
        # XM430 firmware v45+ answers FAST_SYNC_READ; older servos ignore the instruction
        # (it is broadcast, so they send nothing back at all)
        self.fast_sync_read = fast_sync_read
        self.lock = threading.RLock()
        self.instructions = 0  # instruction packets handled
        self.counts: Counter[int] = Counter()  # of them, by instruction byte
        self.crc_errors = 0

    # -- test hooks ------------------------------------------------------------
    def inject(self, dxl_id: int, bits: HardwareError, now: float) -> None:
        """Raise a hardware error on one servo (overload, overheating, ...)."""
        with self.lock:
            self._servo(dxl_id).raise_hardware_error(bits, now)

    def _servo(self, dxl_id: int) -> VirtualServo:
        try:
            return self.servos[dxl_id]
        except KeyError:
            raise SimError(f"no virtual servo {dxl_id}; ids are {sorted(self.servos)}") from None

    def update(self, now: float) -> None:
        with self.lock:
            for s in self.servos.values():
                s.update(now)
            if self.backend is not None:
                motion = self.backend.step(now, {i: s.goal_setpoint() for i, s in self.servos.items()})
                for i, m in motion.items():
                    if i in self.servos:
                        self.servos[i].motion = m
                        self.servos[i]._refresh_present()

    # -- dispatch ------------------------------------------------------------------
    def handle(self, packet: Packet, now: float) -> Iterator[Reply]:
        """The replies to one instruction, produced one at a time (consume them in order)."""
        with self.lock:
            self.instructions += 1
            self.counts[packet.instruction] += 1
            if self.backend is not None:
                self.update(now)  # physics for every joint; the servos' own model is lazy:
            # each servo brings itself up to `now` when an instruction reaches it
            if not packet.crc_ok:
                self.crc_errors += 1
                s = self._live(packet.id)
                return iter(self._status(s, StatusError.CRC) if s else [])
            handler = _HANDLERS.get(packet.instruction)
            if handler is None:
                s = self._live(packet.id)
                return iter(self._status(s, StatusError.INSTRUCTION) if s else [])
            if packet.instruction == Instruction.FAST_SYNC_READ and not self.fast_sync_read:
                return iter([])
            if packet.instruction in (Instruction.SYNC_READ, Instruction.BULK_READ,
                                      Instruction.FAST_SYNC_READ):
                return handler(self, packet, now)  # a generator: takes the lock per reply
            return iter(handler(self, packet, now))

    def _live(self, dxl_id: int) -> VirtualServo | None:
        s = self.servos.get(dxl_id)
        if s is None or self.faults.is_offline(dxl_id):
            return None
        return s

    def _targets(self, packet: Packet, now: float) -> list[VirtualServo]:
        if packet.id == BROADCAST_ID:
            found = [s for i, s in sorted(self.servos.items()) if not self.faults.is_offline(i)]
        else:
            s = self._live(packet.id)
            found = [s] if s else []
        for s in found:
            s.heard(now)
        return found

    def _reply(self, s: VirtualServo, error: StatusError, params: bytes, level: int) -> list[Reply]:
        """A status packet, unless Status Return Level says stay quiet or a fault says so."""
        if s.get(Reg.STATUS_RETURN_LEVEL) < level:
            return []
        action = self.faults.next_reply(s.id)
        if not action.send:
            return []
        data = encode_status(s.id, s.error_byte(error), params)
        if action.corrupt:
            data = data[:-2] + bytes((data[-2] ^ 0xFF, data[-1] ^ 0xFF))
        delay = s.get(Reg.RETURN_DELAY_TIME) * s.table.return_delay_unit_s + action.delay
        return [Reply(s.id, data, delay)]

    def _status(self, s: VirtualServo, error: StatusError, params: bytes = b"") -> list[Reply]:
        return self._reply(s, error, params, level=2)

    # -- instructions ------------------------------------------------------------
    def _ping(self, p: Packet, now: float) -> list[Reply]:
        out = []
        for s in self._targets(p, now):
            model = s.get(Reg.MODEL_NUMBER)
            params = bytes((model & 0xFF, model >> 8, s.get(Reg.FIRMWARE_VERSION)))
            out += self._reply(s, StatusError.NONE, params, level=0)
        return out

    def _read(self, p: Packet, now: float) -> list[Reply]:
        if p.id == BROADCAST_ID:
            return []
        targets = self._targets(p, now)
        if not targets:
            return []
        s = targets[0]
        if len(p.params) != 4:
            return self._status(s, StatusError.DATA_LENGTH)
        address, length = _u16(p.params, 0), _u16(p.params, 2)
        error, data = s.read(address, length)
        return self._reply(s, error, data, level=1)

    def _write(self, p: Packet, now: float) -> list[Reply]:
        out = []
        for s in self._targets(p, now):
            if len(p.params) < 3:
                error = StatusError.DATA_LENGTH
            else:
                error = s.write(_u16(p.params, 0), p.params[2:], now)
            if p.id != BROADCAST_ID:
                out += self._status(s, error)
        return out

    def _reg_write(self, p: Packet, now: float) -> list[Reply]:
        out = []
        for s in self._targets(p, now):
            error = StatusError.DATA_LENGTH if len(p.params) < 3 else s.check_write(_u16(p.params, 0), p.params[2:])
            if not error:
                s.registered = (_u16(p.params, 0), bytes(p.params[2:]))
                s._set(Reg.REGISTERED_INSTRUCTION, 1)
            if p.id != BROADCAST_ID:
                out += self._status(s, error)
        return out

    def _action(self, p: Packet, now: float) -> list[Reply]:
        out = []
        for s in self._targets(p, now):
            error = StatusError.NONE
            if s.registered is not None:
                error = s.write(*s.registered, now)
                s.registered = None
                s._set(Reg.REGISTERED_INSTRUCTION, 0)
            if p.id != BROADCAST_ID:
                out += self._status(s, error)
        return out

    def _reboot(self, p: Packet, now: float) -> list[Reply]:
        out = []
        for s in self._targets(p, now):
            if p.id != BROADCAST_ID:
                out += self._status(s, StatusError.NONE)  # answered before it restarts
            s.reboot(now)
        return out

    def _sync_read(self, p: Packet, now: float) -> Iterator[Reply]:
        if len(p.params) < 5:
            return
        address, length = _u16(p.params, 0), _u16(p.params, 2)
        for dxl_id in p.params[4:]:
            with self.lock:
                s = self._live(dxl_id)
                if s is None:
                    continue  # the next servo answers after its own return delay
                s.heard(now)
                error, data = s.read(address, length)
                replies = self._reply(s, error, data, level=1)
            yield from replies

    def _fast_sync_read(self, p: Packet, now: float) -> Iterator[Reply]:
        """One status packet from BROADCAST_ID, each listed servo appending its block in
        turn (dynamixel.packet). A servo that stays silent (offline, Status Return Level,
        an injected drop) leaves the packet cut short there, as on a real chain."""
        if len(p.params) < 5:
            return
        address, length = _u16(p.params, 0), _u16(p.params, 2)
        ids = p.params[4:]
        head = fast_status_head(len(ids), length)
        crc = crc16(head)
        for k, dxl_id in enumerate(ids):
            with self.lock:
                s = self._live(dxl_id)
                if s is None or s.get(Reg.STATUS_RETURN_LEVEL) < 1:
                    return
                s.heard(now)
                error, data = s.read(address, length)
                action = self.faults.next_reply(s.id)
                if not action.send:
                    return
                block, crc = fast_status_block(s.error_byte(error), s.id, data, crc)
                if action.corrupt:
                    block = block[:-2] + bytes((block[-2] ^ 0xFF, block[-1] ^ 0xFF))
                # the first servo waits its return delay; the others follow on its heels
                delay = action.delay + (s.get(Reg.RETURN_DELAY_TIME) * s.table.return_delay_unit_s
                                        if k == 0 else 0.0)
            yield Reply(s.id, head + block if k == 0 else block, delay, more=k < len(ids) - 1)

    def _sync_write(self, p: Packet, now: float) -> list[Reply]:
        if len(p.params) < 5:
            return []
        address, length = _u16(p.params, 0), _u16(p.params, 2)
        body = p.params[4:]
        for k in range(0, len(body) - length, length + 1):
            s = self._live(body[k])
            if s is not None:
                s.heard(now)
                s.write(address, body[k + 1 : k + 1 + length], now)
        return []

    def _bulk_read(self, p: Packet, now: float) -> Iterator[Reply]:
        for k in range(0, len(p.params) - 4, 5):
            with self.lock:
                s = self._live(p.params[k])
                if s is None:
                    continue
                s.heard(now)
                error, data = s.read(_u16(p.params, k + 1), _u16(p.params, k + 3))
                replies = self._reply(s, error, data, level=1)
            yield from replies

    def _bulk_write(self, p: Packet, now: float) -> list[Reply]:
        k, n = 0, len(p.params)
        while k + 5 <= n:
            dxl_id, address, length = p.params[k], _u16(p.params, k + 1), _u16(p.params, k + 3)
            data = p.params[k + 5 : k + 5 + length]
            s = self._live(dxl_id)
            if s is not None:
                s.heard(now)
                s.write(address, data, now)
            k += 5 + length
        return []


def _u16(b: bytes, i: int) -> int:
    return b[i] | (b[i + 1] << 8)


_HANDLERS = {
    Instruction.PING: VirtualChain._ping,
    Instruction.READ: VirtualChain._read,
    Instruction.WRITE: VirtualChain._write,
    Instruction.REG_WRITE: VirtualChain._reg_write,
    Instruction.ACTION: VirtualChain._action,
    Instruction.REBOOT: VirtualChain._reboot,
    Instruction.SYNC_READ: VirtualChain._sync_read,
    Instruction.SYNC_WRITE: VirtualChain._sync_write,
    Instruction.FAST_SYNC_READ: VirtualChain._fast_sync_read,
    Instruction.BULK_READ: VirtualChain._bulk_read,
    Instruction.BULK_WRITE: VirtualChain._bulk_write,
}
