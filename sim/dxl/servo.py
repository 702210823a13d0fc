"""One virtual XM430-W350: its control-table memory and how it behaves.

Behaviour modelled (e-manual, XM430-W350): EEPROM write-protected while torque
is on (Access error); Goal Position outside Min/Max Position Limit is refused
(Data Limit error); other out-of-range values give a Data Range error; nothing
is written when a write is refused. Hardware Error Status latches its bits, sets
the alert bit of every status packet, and a bit that is in the Shutdown mask
drops torque until REBOOT. The Bus Watchdog (20 ms units) stops the servo when
no instruction reached it in time while torque is on; it then reads -1 and Goal
writes give a Data Range error until it is written 0. Motion follows Profile
Velocity and Profile Acceleration (0 = unlimited), in position mode only.
"""

from __future__ import annotations

import math
import struct
from collections import deque
from dataclasses import dataclass

from dynamixel.control_table import ControlTable, Register, load_control_table, register_names
from dynamixel.protocol import ALERT_BIT, HardwareError, StatusError

Reg = register_names()  # the Reg members, looked up quicker (see register_names)

# registers the motion model writes; reading one first brings them up to date
_PRESENT = frozenset({Reg.PRESENT_POSITION, Reg.PRESENT_VELOCITY, Reg.PRESENT_CURRENT, Reg.MOVING,
                      Reg.POSITION_TRAJECTORY, Reg.VELOCITY_TRAJECTORY})
AMBIENT_TEMPERATURE = 30  # [degC]
_STRUCT_CODES = {1: "b", 2: "h", 4: "i", 8: "q"}  # signed; upper case: unsigned
_LAYOUTS: dict[int, tuple[ControlTable, dict, dict]] = {}  # id(table) -> (table, readers, writers)


def _layout(table: ControlTable) -> tuple[dict, dict]:
    """Per register of a table: (unpack_from, address), so that unpack_from(memory,
    address)[0] is its value as Register.decode reads it, and (address, end, size, signed)
    to write it; built once per table. The register access is the emulator's innermost
    loop (hundreds of reads per bus cycle)."""
    hit = _LAYOUTS.get(id(table))
    if hit is None or hit[0] is not table:
        readers, writers = {}, {}
        for name, reg in table.registers.items():
            code = _STRUCT_CODES.get(reg.size)
            if code is not None:
                readers[name] = (struct.Struct("<" + (code if reg.signed else code.upper())).unpack_from, reg.address)
            else:  # a width struct has no code for
                readers[name] = (lambda memory, address, r=reg: (
                    int.from_bytes(memory[address : address + r.size], "little", signed=r.signed),), reg.address)
            writers[name] = (reg.address, reg.end, reg.size, reg.signed)
        hit = _LAYOUTS[id(table)] = (table, readers, writers)
    return hit[1], hit[2]


@dataclass
class MotionState:
    """What the motor is doing, in ticks: the servo's own model or a backend's."""

    position: float  # [tick]
    velocity: float = 0.0  # [tick/s]
    current: float = 0.0  # [A]


class VirtualServo:
    """Memory + behaviour of one servo. Not thread-safe: the chain serialises access."""

    def __init__(self, dxl_id: int, table: ControlTable | None = None, position: int | None = None):
        self.table = table or load_control_table()
        self._regs = self.table.registers
        self._readers, self._writers = _layout(self.table)
        self._dirty = True  # present-value registers need a refresh before the next read
        self.memory = bytearray(self.table.size)
        for reg in self.table.registers.values():
            self.memory[reg.address : reg.end] = reg.encode(reg.default)
        self._set(Reg.ID, dxl_id)
        start = self.table.center_tick if position is None else position
        self.motion = MotionState(float(start))
        self.setpoint = float(start)  # profile generator output [tick]
        self.setpoint_velocity = 0.0  # [tick/s]
        self.last_instruction_time: float | None = None
        self.last_update: float | None = None
        self.watchdog_expired = False
        self.registered: tuple[int, bytes] | None = None  # REG_WRITE (address, data)
        self.reboots = 0
        self.goal_writes: deque[int] = deque(maxlen=100_000)  # every Goal Position that reached it [tick]
        self.goal_log: deque[tuple[float, int]] = deque(maxlen=1_000_000)  # (time [s], tick) of each
        self._refresh_present()

    # -- register access -------------------------------------------------
    # Registers the motion model never writes (not in _PRESENT) are read straight from
    # memory below, without get()'s refresh check: the same value, one call less.
    @property
    def id(self) -> int:
        unpack_from, address = self._readers[Reg.ID]
        return unpack_from(self.memory, address)[0]

    def get(self, name: Reg) -> int:
        if self._dirty and name in _PRESENT:
            self._refresh_present()
        unpack_from, address = self._readers[name]
        return unpack_from(self.memory, address)[0]

    def _set(self, name: Reg, value: int) -> None:
        address, end, size, signed = self._writers[name]
        self.memory[address:end] = int(value).to_bytes(size, "little", signed=signed)

    @property
    def torque_on(self) -> bool:
        unpack_from, address = self._readers[Reg.TORQUE_ENABLE]
        return unpack_from(self.memory, address)[0] == 1

    def error_byte(self, error: StatusError = StatusError.NONE) -> int:
        unpack_from, address = self._readers[Reg.HARDWARE_ERROR_STATUS]
        return int(error) | (ALERT_BIT if unpack_from(self.memory, address)[0] else 0)

    def read(self, address: int, length: int) -> tuple[StatusError, bytes]:
        if length < 1 or address + length > len(self.memory):
            return StatusError.ACCESS, b""
        if self._dirty:
            self._refresh_present()
        return StatusError.NONE, bytes(self.memory[address : address + length])

    def check_write(self, address: int, data: bytes) -> StatusError:
        """Why this write would be refused (NONE when it would be accepted)."""
        if not data or address + len(data) > len(self.memory):
            return StatusError.DATA_LENGTH
        touched = self.table.overlapping(address, len(data))
        for reg in touched:
            if reg.address < address or reg.end > address + len(data):
                return StatusError.DATA_LENGTH  # partial register
            if not reg.writable:
                return StatusError.ACCESS
            if reg.eeprom and self.torque_on:
                return StatusError.ACCESS
            value = reg.decode(data[reg.address - address : reg.end - address])
            error = self._check_value(reg, value)
            if error:
                return error
        return StatusError.NONE

    def _check_value(self, reg: Register, value: int) -> StatusError:
        if reg.name is Reg.GOAL_POSITION:
            if self.watchdog_expired:
                return StatusError.DATA_RANGE
            lo, hi = self.get(Reg.MIN_POSITION_LIMIT), self.get(Reg.MAX_POSITION_LIMIT)
            if self.get(Reg.OPERATING_MODE) == self.table.position_control_mode and not lo <= value <= hi:
                return StatusError.DATA_LIMIT
            return StatusError.NONE
        if reg.name in (Reg.GOAL_VELOCITY, Reg.GOAL_CURRENT, Reg.GOAL_PWM) and self.watchdog_expired:
            return StatusError.DATA_RANGE
        if reg.name is Reg.TORQUE_ENABLE and value == 1 and self.get(Reg.HARDWARE_ERROR_STATUS):
            return StatusError.RESULT_FAIL  # a shutdown latched: only REBOOT re-enables
        if reg.name is Reg.BUS_WATCHDOG and value != 0 and self.watchdog_expired:
            return StatusError.DATA_RANGE  # clear with 0 first
        return StatusError.NONE if reg.in_range(value) else StatusError.DATA_RANGE

    def write(self, address: int, data: bytes, now: float) -> StatusError:
        goal = self.table[Reg.GOAL_POSITION]
        if self._touches(address, len(data), Reg.GOAL_POSITION) and address <= goal.address \
                and goal.end <= address + len(data):
            tick = goal.decode(data[goal.address - address : goal.end - address])
            self.goal_writes.append(tick)
            self.goal_log.append((now, tick))
        error = self.check_write(address, data)
        if error:
            return error
        self.update(now)
        was_on = self.torque_on
        for reg in self.table.overlapping(address, len(data)):
            value = reg.decode(data[reg.address - address : reg.end - address])
            self._set(reg.name, value)
            if reg.name is Reg.BUS_WATCHDOG and value == 0:
                self.watchdog_expired = False
            if reg.name is Reg.TEMPERATURE_LIMIT:
                self._check_temperature()
        if self.torque_on and not was_on:
            # torque on holds the present position until a new goal arrives
            self.setpoint = self.motion.position
            self.setpoint_velocity = 0.0
            if not self._touches(address, len(data), Reg.GOAL_POSITION):
                self._set(Reg.GOAL_POSITION, round(self.motion.position))
        return StatusError.NONE

    def _touches(self, address: int, length: int, name: Reg) -> bool:
        reg = self.table[name]
        return reg.address < address + length and reg.end > address

    # -- events ------------------------------------------------------------
    def heard(self, now: float) -> None:
        """An instruction addressed to this servo arrived (feeds the bus watchdog)."""
        self.update(now)
        self.last_instruction_time = now

    def raise_hardware_error(self, bits: HardwareError, now: float) -> None:
        self.update(now)
        self._set(Reg.HARDWARE_ERROR_STATUS, self.get(Reg.HARDWARE_ERROR_STATUS) | int(bits))
        if bits & HardwareError.OVERHEATING:
            self._set(Reg.PRESENT_TEMPERATURE, self.get(Reg.TEMPERATURE_LIMIT) + 5)
        if bits & HardwareError.OVERLOAD:
            self.motion.current = self.get(Reg.CURRENT_LIMIT) * self.table.current_unit_a
        if self.get(Reg.SHUTDOWN) & int(bits):
            self._set(Reg.TORQUE_ENABLE, 0)
        self._check_temperature()
        self._refresh_present()

    def reboot(self, now: float) -> None:
        """RAM back to defaults (torque off, errors cleared); EEPROM and position kept."""
        self.update(now)
        for reg in self.table.registers.values():
            if not reg.eeprom:
                self.memory[reg.address : reg.end] = reg.encode(reg.default)
        self._set(Reg.PRESENT_TEMPERATURE, AMBIENT_TEMPERATURE)
        self.watchdog_expired = False
        self.registered = None
        self.motion.velocity = 0.0
        self.motion.current = 0.0
        self.setpoint = self.motion.position
        self.setpoint_velocity = 0.0
        self.reboots += 1
        self._refresh_present()

    # -- time ----------------------------------------------------------------
    def update(self, now: float) -> None:
        """Advance the profile generator (and, without a backend, the motor) to `now` [s]."""
        if self.last_update is None:
            self.last_update = now
            return
        dt = now - self.last_update
        if dt <= 0:
            return
        self.last_update = now
        self._check_watchdog(now)
        self._advance_profile(dt)
        self._dirty = True

    def _check_watchdog(self, now: float) -> None:
        limit = self.get(Reg.BUS_WATCHDOG)
        if self.watchdog_expired or limit <= 0 or not self.torque_on:
            return
        if self.last_instruction_time is not None and now - self.last_instruction_time > limit * self.table.watchdog_unit_s:
            self.watchdog_expired = True
            self._set(Reg.BUS_WATCHDOG, -1)
            self._set(Reg.GOAL_POSITION, round(self.setpoint))

    def goal_ticks(self) -> float | None:
        """Where the motor is driven [tick], or None when it is limp (torque off)."""
        r, m = self._readers, self.memory
        (torque, at), (mode, am), (goal, ag) = r[Reg.TORQUE_ENABLE], r[Reg.OPERATING_MODE], r[Reg.GOAL_POSITION]
        if torque(m, at)[0] != 1 or mode(m, am)[0] != self.table.position_control_mode:
            return None
        return float(goal(m, ag)[0])

    def goal_setpoint(self) -> float | None:
        """The profile generator's output [tick] a motor backend should track; None = limp."""
        return None if self.goal_ticks() is None else self.setpoint

    def _advance_profile(self, dt: float) -> None:
        goal = self.goal_ticks()
        if goal == self.setpoint and self.setpoint_velocity == 0.0:
            return  # holding: nothing to integrate
        if goal is None or self.watchdog_expired:
            self.setpoint_velocity = 0.0
            if goal is None:
                self.setpoint = self.motion.position
            return
        ticks = self.table.ticks_per_revolution
        pv = self.get(Reg.PROFILE_VELOCITY)
        pa = self.get(Reg.PROFILE_ACCELERATION)
        vmax = (pv * self.table.velocity_unit_rpm if pv > 0 else self.table.no_load_speed_rpm) * ticks / 60.0
        amax = pa * self.table.acceleration_unit_rpm2 * ticks / 3600.0 if pa > 0 else math.inf
        steps = max(1, min(200, math.ceil(dt / 0.001)))
        h = dt / steps
        x, v = self.setpoint, self.setpoint_velocity
        if math.isfinite(amax):
            for _ in range(steps):
                d = goal - x
                if d == 0 and v == 0:
                    break
                v_stop = math.sqrt(2 * amax * abs(d))
                v_des = math.copysign(min(vmax, v_stop), d)
                v += max(-amax * h, min(amax * h, v_des - v))
                nx = x + v * h
                if (goal - nx) * d <= 0:  # reached or passed the goal
                    x, v = goal, 0.0
                else:
                    x = nx
        else:  # unlimited acceleration: full speed toward the goal each step
            for _ in range(steps):
                d = goal - x
                if d == 0 and v == 0:
                    break
                v = math.copysign(vmax, d)  # min(vmax, inf): vmax
                nx = x + v * h
                if (goal - nx) * d <= 0:  # reached or passed the goal
                    x, v = goal, 0.0
                else:
                    x = nx
        self.setpoint, self.setpoint_velocity = x, v
        if not self.backed:
            self.motion.position, self.motion.velocity = x, v

    backed = False  # set by the chain when a backend supplies the motion

    def _refresh_present(self) -> None:
        self._dirty = False
        table, motion, r = self.table, self.motion, self._readers
        ticks = table.ticks_per_revolution
        vel_unit = table.velocity_unit_rpm * ticks / 60.0  # [tick/s] per register unit
        unpack_from, address = r[Reg.CURRENT_LIMIT]
        limit = unpack_from(self.memory, address)[0]
        goal = self.goal_ticks()
        unpack_from, address = r[Reg.MOVING_THRESHOLD]
        moving = goal is not None and (
            abs(goal - motion.position) > unpack_from(self.memory, address)[0] or self.setpoint_velocity != 0
        )
        # none of the registers read above is among those written here: all values first,
        # then the bytes, as _set writes them
        memory, w = self.memory, self._writers
        for name, value in (
            (Reg.PRESENT_POSITION, round(motion.position)),
            (Reg.PRESENT_VELOCITY, round(motion.velocity / vel_unit)),
            (Reg.POSITION_TRAJECTORY, round(self.setpoint)),
            (Reg.VELOCITY_TRAJECTORY, round(self.setpoint_velocity / vel_unit)),
            (Reg.PRESENT_CURRENT, max(-limit, min(limit, round(motion.current / table.current_unit_a)))),
            (Reg.MOVING, int(moving)),
        ):
            address, end, size, signed = w[name]
            memory[address:end] = int(value).to_bytes(size, "little", signed=signed)

    def _check_temperature(self) -> None:
        """Present Temperature above Temperature Limit: the overheating error (and shutdown)."""
        if self.get(Reg.PRESENT_TEMPERATURE) > self.get(Reg.TEMPERATURE_LIMIT):
            bits = self.get(Reg.HARDWARE_ERROR_STATUS) | HardwareError.OVERHEATING
            self._set(Reg.HARDWARE_ERROR_STATUS, bits)
            if self.get(Reg.SHUTDOWN) & HardwareError.OVERHEATING:
                self._set(Reg.TORQUE_ENABLE, 0)
