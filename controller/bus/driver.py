"""The Dynamixel bus driver: scan, check, configure, move and read a servo table.

    table = load_servo_table("op3")
    with DynamixelBus("/dev/ttyUSB0", 2_000_000, table) as bus, bus.stop_on_signals():
        bus.check_models()
        bus.configure()
        bus.torque_on()
        while running:
            state = bus.cycle(goals)   # sync write goals, sync read current/velocity/position

The cycle's read is one FAST_SYNC_READ (one status packet for all servos) where the
servos answer it, found out in configure(); otherwise, and for every retry, a
SYNC_READ (a status packet per servo, so a missing servo is named).

Every SDK call runs on the port thread (port.py). Goals are checked (NaN ->
error, nothing sent), clamped to the joint limits, moved toward under the
velocity and acceleration caps (max_velocity, max_acceleration) over the
monotonic time since the previous goal write, capped per cycle (max_step) and
then converted to ticks inside Min/Max Position Limit, which configure() also
writes into each servo: whatever the caller's timing, the goals on the wire
never move faster than the caps. A failed cycle is retried; failures are tolerated within the
error budget, then the driver stops the robot (torque off) and raises
SafeStopError. Hardware errors (alert bit in a status packet) make the driver
read Hardware Error Status, stop the robot and raise HardwareFaultError. Torque
goes off on close(), on SIGINT/SIGTERM (stop_on_signals) and on fatal errors.
The servos' own Bus Watchdog (watchdog_s) is off while torque_on() switches them on
one by one, then armed for all at once; cycle() reads it back every watchdog_check_s
and holds a servo it had stopped where it stands, re-armed (docs/bus.md).
"""

from __future__ import annotations

import atexit
import struct
import sys
import time
from collections.abc import Iterable, Sequence
from contextlib import AbstractContextManager, contextmanager
from typing import NamedTuple

import numpy as np
from dynamixel_sdk import COMM_RX_CORRUPT, COMM_SUCCESS, GroupSyncWrite
from dynamixel_sdk.protocol2_packet_handler import (
    PKT_ERROR,
    PKT_ID,
    PKT_INSTRUCTION,
    PKT_LENGTH_H,
    PKT_LENGTH_L,
    PKT_PARAMETER0,
)

from controller.bus.conversion import Converter
from controller.bus.errors import (
    BusConfigError,
    BusError,
    CommunicationError,
    HardwareFaultError,
    PortLostError,
    SafeStopError,
    ServoStatusError,
)
from controller.bus.port import SDK_LATENCY_MS, PortThread
from controller.bus.safety import ErrorBudget, StepLimiter, stop_on_signals
from controller.bus.usb_latency import check
from controller.bus.wire import cycle_bytes
from controller.safety import RateLimiter, SafetyConfig
from dynamixel.control_table import ControlTable, Reg, Register, load_control_table
from dynamixel.packet import FAST_BLOCK_EXTRA, split_fast_status
from dynamixel.protocol import (
    ALERT_BIT,
    BITS_PER_BYTE,
    BROADCAST_ID,
    ERROR_NUMBER_MASK,
    INSTRUCTION_LENGTH_EXTRA,
    INSTRUCTION_OVERHEAD,
    STATUS_LENGTH_EXTRA,
    STATUS_OVERHEAD,
    Instruction,
    StatusError,
    describe_hardware_error,
    describe_status_error,
)
from dynamixel.servo_table import ServoTable

RETRYABLE_STATUS = {StatusError.CRC}  # a servo saw a garbled packet: sending again can help


class BusState(NamedTuple):
    position: np.ndarray  # (n,) [rad], robot joint order
    velocity: np.ndarray  # (n,) [rad/s]
    current: np.ndarray  # (n,) [A]
    stamp: float  # time.monotonic() [s] of the read
    fresh: bool  # False: this cycle's read failed within the error budget; last good values


class _Reply(NamedTuple):
    data: bytes | None
    result: int
    error: int


def _status_params(rx) -> int:
    """Parameter bytes of a status packet (LEN counts INST, ERROR and the CRC too)."""
    return (rx[PKT_LENGTH_L] | (rx[PKT_LENGTH_H] << 8)) - STATUS_LENGTH_EXTRA


def _txrx(p, ph, dxl_id: int, instruction: int, params: bytes, n_reply: int):
    """One instruction through the SDK's txRxPacket; the reply must carry exactly `n_reply`
    parameter bytes. A reply of another shape is a stale packet (the late answer to an
    earlier request from this id) that the SDK would accept: report it as corrupt.
    -> (reply params | None, result, error byte)."""
    tx = [0] * (INSTRUCTION_OVERHEAD + len(params))
    length = len(params) + INSTRUCTION_LENGTH_EXTRA
    tx[PKT_ID], tx[PKT_LENGTH_L], tx[PKT_LENGTH_H] = dxl_id, length & 0xFF, length >> 8
    tx[PKT_INSTRUCTION] = instruction
    tx[PKT_PARAMETER0 : PKT_PARAMETER0 + len(params)] = list(params)
    rx, result, error = ph.txRxPacket(p, tx)
    if result != COMM_SUCCESS:
        return None, result, 0
    if _status_params(rx) != n_reply:
        return None, COMM_RX_CORRUPT, 0
    return bytes(rx[PKT_PARAMETER0 + 1 : PKT_PARAMETER0 + 1 + n_reply]), result, error


def _read_rx(p, ph, dxl_id: int, length: int):
    """The SDK's readRx, plus the shape check of `_txrx` -> (data | None, result, error)."""
    while True:
        rx, result = ph.rxPacket(p, False)
        if result != COMM_SUCCESS or rx[PKT_ID] == dxl_id:
            break
    if result != COMM_SUCCESS:
        return None, result, 0
    if _status_params(rx) != length:
        return None, COMM_RX_CORRUPT, 0
    return bytes(rx[PKT_PARAMETER0 + 1 : PKT_PARAMETER0 + 1 + length]), result, rx[PKT_ERROR]


_STRUCT_CODES = {1: "b", 2: "h", 4: "i", 8: "q"}  # signed; upper case: unsigned


def _fields_struct(span: tuple[int, int], regs: Sequence[Register]) -> struct.Struct | None:
    """A struct that unpacks the span's bytes into the registers' values (each as
    Register.decode reads it), in the order given; None when they do not fit one (a
    register size struct has no code for, or registers overlapping)."""
    address, length = span
    fmt, at = "<", 0
    for reg in sorted(regs, key=lambda r: r.address):
        code = _STRUCT_CODES.get(reg.size)
        if code is None or reg.address - address < at or reg.end - address > length:
            return None
        fmt += "x" * (reg.address - address - at) + (code if reg.signed else code.upper())
        at = reg.end - address
    fmt += "x" * (length - at)
    order = sorted(range(len(regs)), key=lambda k: regs[k].address)
    if order != list(range(len(regs))):  # unpack's order is by address
        return None
    return struct.Struct(fmt)


def scan_port(path: str, baud: int, ids: Iterable[int] | None = None, latency_ms: float = SDK_LATENCY_MS,
              ) -> dict[int, int]:
    """{id: model number} on a port, without a servo table. ids=None: one broadcast ping."""
    port = PortThread(path, baud, latency_ms)
    port.open()
    try:
        if ids is None:
            found, result = port.call(lambda p, ph: ph.broadcastPing(p), "broadcast ping")
            return {i: v[0] for i, v in sorted(found.items())}
        out = {}
        for i in ids:
            for _ in range(2):  # a second try: one lost reply should not hide a servo
                data, result, _ = port.call(lambda p, ph, i=i: _txrx(p, ph, i, Instruction.PING, b"", 3),
                                            f"ping servo {i}")
                if result == COMM_SUCCESS:
                    out[i] = data[0] | (data[1] << 8)
                    break
        return out
    finally:
        port.close()


class DynamixelBus(AbstractContextManager):
    def __init__(
        self,
        port: str,
        baud: int,
        table: ServoTable,
        *,
        retries: int = 3,
        error_budget_s: float = 0.5,
        max_step: float = 0.1,  # [rad] per cycle
        max_velocity: float | None = SafetyConfig.max_velocity,  # [rad/s] of the goals sent; None: off
        max_acceleration: float = SafetyConfig.max_acceleration,  # [rad/s^2]
        max_dt: float = 0.02,  # [s] the longest time step one write may use (after a pause: from rest)
        watchdog_s: float = 0.1,  # servo-side Bus Watchdog; 0 disables
        watchdog_check_s: float = 0.25,  # [s] how often cycle() reads Bus Watchdog back (a tripped servo is re-held)
        return_delay: int = 1,  # Return Delay Time register [2 us]
        profile_velocity: int = 0,  # Profile Velocity register (0 = unlimited)
        profile_acceleration: int = 0,  # Profile Acceleration register (0 = unlimited)
        latency_ms: float = SDK_LATENCY_MS,  # the adapter's latency timer; arms reply timeouts
        fast_read: bool | None = None,  # FAST_SYNC_READ: None = where the servos answer it
        setup_patience_s: float = 1.0,  # [s] start-up transactions retry this long past `retries`
        log=None,
    ):
        if retries < 1:
            raise BusConfigError(f"retries must be >= 1, got {retries}")
        self.table = table
        tables = {load_control_table(r.model).model for r in table}
        if len(tables) != 1:
            raise BusConfigError(f"one bus drives one control-table layout; the table mixes {sorted(tables)}")
        self.ct: ControlTable = load_control_table(table[0].model)
        self.conv = Converter(table)
        self.retries = retries
        if setup_patience_s < 0:
            raise BusConfigError(f"setup_patience_s must be >= 0 s, got {setup_patience_s}")
        self.setup_patience_s = setup_patience_s
        self._patience = 0.0  # [s] the retry time of the transaction now: setup_patience_s while setting up
        self.budget = ErrorBudget(error_budget_s)
        self.limiter = StepLimiter(max_step)
        self.rate = None if max_velocity is None else RateLimiter(self.conv.lower, self.conv.upper, max_velocity,
                                                                  max_acceleration, max_dt)
        self.max_dt = max_dt
        self._rate_t: float | None = None  # time.monotonic() of the last goal write
        self._pending: tuple | None = None  # (goals [rad], velocity [rad/s], time) of the job not yet sent
        self.watchdog_units = round(watchdog_s / self.ct.watchdog_unit_s)
        if not 0 <= self.watchdog_units <= self.reg(Reg.BUS_WATCHDOG).max:
            raise BusConfigError(f"watchdog_s {watchdog_s} s is outside 0..{self.reg(Reg.BUS_WATCHDOG).max * self.ct.watchdog_unit_s} s")
        if not watchdog_check_s > 0:
            raise BusConfigError(f"watchdog_check_s must be > 0 s, got {watchdog_check_s}")
        self.watchdog_check_s = watchdog_check_s
        self._watchdog_read_at = 0.0  # time.monotonic() of the last read of Bus Watchdog
        self.return_delay = return_delay
        self.profile = (profile_velocity, profile_acceleration)
        self._port = PortThread(port, baud, latency_ms)
        self.log = log or (lambda msg: print(f"bus: {msg}", file=sys.stderr))
        self.ids = list(table.ids)
        self.fast_read = fast_read  # None until configure() has asked the servos
        self.stopped: str | None = None  # why the driver stopped, once it has
        self.torque_is_on = False
        self._last: BusState | None = None
        self._last_contact: float | None = None  # time.monotonic() the servos last heard from the driver
        self.stats = {"cycles": 0, "retries": 0, "failed_cycles": 0, "clamped": 0, "capped": 0,
                      "rate_limited": 0, "watchdog_trips": 0}
        first, last = Reg.PRESENT_CURRENT, Reg.PRESENT_POSITION
        self._state_span = self.ct.span(first, last)
        self._state_struct = _fields_struct(self._state_span,
                                            [self.reg(r) for r in (first, Reg.PRESENT_VELOCITY, last)])

    # -- lifetime -------------------------------------------------------------------
    def reg(self, name: Reg) -> Register:
        return self.ct[name]

    def open(self) -> DynamixelBus:
        self._port.open()
        atexit.register(self.close)  # torque off even if the program forgets to close
        try:
            self._check_usb_latency()
        except BaseException:
            self.close()
            raise
        return self

    def _check_usb_latency(self) -> None:
        """Read the USB adapter's latency timer: warn with the fix when it is long, arm the
        reply timeouts for it, and keep the cycle rate it allows (`usb`, and in stats)."""

        _, span = self._state_span
        b = cycle_bytes(len(self.ids), self.reg(Reg.GOAL_POSITION).size, span)
        wire_ms = b["total"] * BITS_PER_BYTE / self._port.baud * 1e3
        self.usb = check(self._port.path, wire_ms)
        if self.usb.timer_ms is not None:
            self.stats["usb_latency_timer_ms"] = self.usb.timer_ms
            self.stats["usb_reachable_hz"] = self.usb.reachable_hz
            # replies wait up to the timer in the adapter: time them out no sooner
            self._port.port.latency_ms = max(self._port.port.latency_ms, float(self.usb.timer_ms))
        if self.usb.warning:
            self.log(self.usb.warning)

    def __enter__(self) -> DynamixelBus:
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Torque off (when the port still works), then close the port."""
        atexit.unregister(self.close)
        try:
            if self._port.is_open and self.torque_is_on:
                self._torque_off_best_effort()
        finally:
            self._port.close()

    def stop_on_signals(self):
        """Context: SIGINT/SIGTERM turn torque off, then interrupt the program."""
        return stop_on_signals(self.safe_stop)

    @property
    def port_path(self) -> str:
        return self._port.path

    # -- low-level transactions (run on the port thread) ---------------------------------
    def _label(self, dxl_id: int) -> str:
        return self.table.label(dxl_id) if dxl_id in self.table.ids else f"servo {dxl_id}"

    def _unicast(self, what: str, dxl_id: int, reg: Register | None, op, tries: int | None = None) -> _Reply:
        """Retry `op(port, ph) -> (data, result, error)` until a clean reply; raise naming
        the servo, register and tries. Alert bits are left for the caller."""
        tries = tries or self.retries
        regname = reg.name.value if reg else "-"
        detail = ""
        attempt = 0
        for attempt in self._attempts(tries):
            data, result, error = self._port.call(op, f"{what} {regname} of {self._label(dxl_id)}")
            if result != COMM_SUCCESS:
                detail = self._port.packet.getTxRxResult(result)
            elif error & ERROR_NUMBER_MASK:
                detail = describe_status_error(error)
                if (error & ERROR_NUMBER_MASK) not in RETRYABLE_STATUS:
                    raise ServoStatusError(what, self._label(dxl_id), regname, attempt, detail, error)
            else:
                if attempt > 1:
                    self.stats["retries"] += attempt - 1
                return _Reply(data, result, error)
        raise CommunicationError(what, self._label(dxl_id), regname, attempt, detail)

    def _attempts(self, tries: int):
        """Attempt numbers 1, 2, ...: `tries` of them, and more while the transaction is
        younger than the set-up patience. A late reply of an earlier try is flushed before
        each transmission (the SDK clears the port), so a retry is never answered by it."""
        end = time.monotonic() + self._patience
        attempt = 0
        while True:
            attempt += 1
            yield attempt
            if attempt >= tries and time.monotonic() >= end:
                return

    @contextmanager
    def _setting_up(self):
        """Start-up (servo check, configuration, torque on) is not real time: its
        transactions retry for `setup_patience_s` before a servo counts as not answering,
        so a host too busy to read a reply within its timeout is not taken for a broken bus
        (the cycle keeps `retries` and the error budget)."""
        old, self._patience = self._patience, self.setup_patience_s
        try:
            yield
        finally:
            self._patience = old

    def read_register(self, dxl_id: int, name: Reg) -> int:
        reg = self.reg(name)
        params = reg.address.to_bytes(2, "little") + reg.size.to_bytes(2, "little")  # READ: address, length
        r = self._unicast("read", dxl_id, reg,
                          lambda p, ph: _txrx(p, ph, dxl_id, Instruction.READ, params, reg.size))
        return reg.decode(bytes(r.data))

    def write_register(self, dxl_id: int, name: Reg, value: int) -> None:
        reg = self.reg(name)
        if not reg.in_range(int(value)):
            raise BusConfigError(f"{name.value} = {value} is out of range for {self._label(dxl_id)}; "
                                 f"valid: {reg.choices or (reg.min, reg.max)}")
        data = list(reg.encode(int(value)))

        def op(p, ph):
            result, error = ph.writeTxRx(p, dxl_id, reg.address, reg.size, data)
            return None, result, error

        self._unicast("write", dxl_id, reg, op)

    def _sync_write_job(self, name: Reg, values: dict[int, int]):
        """A port job sending SYNC_WRITE of `name`; raises CommunicationError if the SDK fails."""
        reg = self.reg(name)
        if not values:  # GroupSyncWrite's own answer to nothing to send
            return self._group_sync_write_job(reg, values)
        # what GroupSyncWrite.makeParam builds from addParam(id, data) per servo: id, data, ...
        param = []
        for dxl_id, v in values.items():
            param.append(dxl_id)
            param.extend(reg.encode(int(v)))

        def job(p, ph):
            result = ph.syncWriteTxOnly(p, reg.address, reg.size, param, len(param))  # GroupSyncWrite.txPacket
            if result != COMM_SUCCESS:
                raise CommunicationError("sync write", "all servos", name.value, 1, ph.getTxRxResult(result))
            job.sent = True

        job.sent = False
        return job

    def _group_sync_write_job(self, reg: Register, values: dict[int, int]):
        params = {dxl_id: list(reg.encode(int(v))) for dxl_id, v in values.items()}

        def job(p, ph):
            group = GroupSyncWrite(p, ph, reg.address, reg.size)
            for dxl_id, data in params.items():
                group.addParam(dxl_id, data)
            result = group.txPacket()
            if result != COMM_SUCCESS:
                raise CommunicationError("sync write", "all servos", reg.name.value, 1, ph.getTxRxResult(result))
            job.sent = True

        job.sent = False
        return job

    def _sync_write(self, name: Reg, values: dict[int, int]) -> None:
        self._port.call(self._sync_write_job(name, values), f"sync write {name.value}")

    def _sync_read_raw(self, address: int, length: int, ids: Sequence[int], before=None):
        """SYNC_READ through the SDK's packet handler, one readRx per servo so that each
        servo's error byte is kept (GroupSyncRead discards it). `before` runs first in the
        same port job (the cycle's sync write: one thread hand-off per cycle). -> {id: _Reply}."""

        def op(p, ph):
            if before is not None:
                before(p, ph)
            out = {}
            result = ph.syncReadTx(p, address, length, list(ids), len(ids), False)
            if result != COMM_SUCCESS:
                return {i: _Reply(None, result, 0) for i in ids}
            p.arm_replies(len(ids), STATUS_OVERHEAD + length)
            for i in ids:
                out[i] = _Reply(*_read_rx(p, ph, i, length))
            return out

        return self._port.call(op, f"sync read at {address}")

    def _fast_sync_read_raw(self, address: int, length: int, ids: Sequence[int], before=None):
        """FAST_SYNC_READ: one status packet with every servo's block, error bytes kept
        (dynamixel.packet.split_fast_status). One failure fails every id. -> {id: _Reply}."""

        def op(p, ph):
            if before is not None:
                before(p, ph)
            result = ph.syncReadTx(p, address, length, list(ids), len(ids), True)
            if result == COMM_SUCCESS:
                p.arm_replies(1, STATUS_OVERHEAD - 1 + len(ids) * (length + FAST_BLOCK_EXTRA))
                rx, result = ph.rxPacket(p, True)
            if result != COMM_SUCCESS:
                return {i: _Reply(None, result, 0) for i in ids}
            blocks = split_fast_status(rx, list(ids), length)
            if blocks is None:  # another packet, or a chain that stopped part way
                return {i: _Reply(None, COMM_RX_CORRUPT, 0) for i in ids}
            return {i: _Reply(bytes(d), COMM_SUCCESS, e) for i, (e, d) in blocks.items()}

        return self._port.call(op, f"fast sync read at {address}")

    def _sync_read(self, what: str, address: int, length: int, ids: Sequence[int], regname: str, before=None):
        """Sync read with retries of the servos that failed; -> ({id: bytes}, alert ids).
        The first try is a FAST_SYNC_READ where the servos answer it; retries are plain
        SYNC_READs of the servos still missing."""
        todo, got, alerts, detail = list(ids), {}, set(), {}
        attempt = 0
        for attempt in self._attempts(self.retries):
            read = self._fast_sync_read_raw if attempt == 1 and self.fast_read else self._sync_read_raw
            replies = read(address, length, todo, before if attempt == 1 else None)
            failed = []
            for i in todo:
                r = replies[i]
                if r.result != COMM_SUCCESS:
                    failed.append(i)
                    detail[i] = self._port.packet.getTxRxResult(r.result)
                    continue
                if r.error & ALERT_BIT:
                    alerts.add(i)
                if r.error & ERROR_NUMBER_MASK:
                    raise ServoStatusError(what, self._label(i), regname, attempt, describe_status_error(r.error),
                                           r.error)
                got[i] = r.data
            if not failed:
                if attempt > 1:
                    self.stats["retries"] += attempt - 1
                return got, alerts
            todo = failed
        names = ", ".join(self._label(i) for i in todo)
        raise CommunicationError(what, names, regname, attempt, detail[todo[0]])

    def _read_all(self, name: Reg, ids: Sequence[int] | None = None) -> dict[int, int]:
        reg = self.reg(name)
        got, _ = self._sync_read("sync read", reg.address, reg.size, ids or self.ids, name.value)
        return {i: reg.decode(d) for i, d in got.items()}

    # -- discovery and configuration ------------------------------------------------------
    def ping(self, dxl_id: int, tries: int | None = None) -> int:
        """Model number of one servo (CommunicationError when it does not answer)."""
        reg = self.reg(Reg.MODEL_NUMBER)
        r = self._unicast("ping", dxl_id, reg, lambda p, ph: _txrx(p, ph, dxl_id, Instruction.PING, b"", 3), tries)
        return reg.decode(r.data[:2])

    def scan(self, ids: Iterable[int] | None = None) -> dict[int, int]:
        """{id: model number} of the servos that answer. ids=None: one broadcast ping."""
        if ids is None:
            found, result = self._port.call(lambda p, ph: ph.broadcastPing(p), "broadcast ping")
            if result != COMM_SUCCESS and not found:
                return {}
            return {i: v[0] for i, v in sorted(found.items())}
        out = {}
        for i in ids:
            try:
                out[i] = self.ping(i, tries=1)
            except PortLostError:
                raise
            except (CommunicationError, ServoStatusError):
                pass  # nobody (sane) at this id
        return out

    def check_models(self) -> dict[int, int]:
        """Ping every servo of the table; error listing the missing or wrong ones."""
        with self._setting_up():
            return self._check_models()

    def _check_models(self) -> dict[int, int]:
        missing, wrong, found = [], [], {}
        for r in self.table:
            try:
                found[r.id] = model = self.ping(r.id)
            except CommunicationError as e:
                if isinstance(e, PortLostError):
                    raise
                missing.append(r.label)
                continue
            expected = load_control_table(r.model).model_number
            if model != expected:
                wrong.append(f"{r.label} is model {model}, the table says {r.model} ({expected})")
        if missing or wrong:
            parts = ([f"not answering: {', '.join(missing)}"] if missing else []) + wrong
            raise BusConfigError("servo check failed on " + self._port.path + ": " + "; ".join(parts))
        return found

    def configure(self, takeover: bool = False) -> None:
        """Position mode, return delay, Min/Max Position Limit from the joint limits, bus
        watchdog and profile. Refuses when a servo already has torque on, unless `takeover`."""
        with self._setting_up():
            self._configure(takeover)

    def _configure(self, takeover: bool) -> None:
        torque = self._read_all(Reg.TORQUE_ENABLE)
        live = [self._label(i) for i, v in torque.items() if v]
        if live and not takeover:
            raise BusConfigError(f"torque is already on at start-up for {', '.join(live)}; refusing to "
                                 "reconfigure a live robot (turn its torque off first, or take it over as it stands: "
                                 "reactor run --takeover; DynamixelBus.configure(takeover=True) in code)")
        if live:
            self._sync_write(Reg.TORQUE_ENABLE, {i: 0 for i in self.ids})
        for k, r in enumerate(self.table):
            self.write_register(r.id, Reg.OPERATING_MODE, self.ct.position_control_mode)
            self.write_register(r.id, Reg.RETURN_DELAY_TIME, self.return_delay)
            self.write_register(r.id, Reg.MIN_POSITION_LIMIT, int(self.conv.tick_min[k]))
            self.write_register(r.id, Reg.MAX_POSITION_LIMIT, int(self.conv.tick_max[k]))
        self._port.port.return_delay_ms = self.return_delay * self.ct.return_delay_unit_s * 1e3
        self._configure_ram(self.ids)
        self._choose_read()

    def _choose_read(self) -> None:
        """Ask the servos for a FAST_SYNC_READ of the cycle's registers once: use it when
        every one answers (XM430 firmware v45+), else SYNC_READ."""
        if self.fast_read is False:
            return
        replies = self._fast_sync_read_raw(*self._state_span, self.ids)
        ok = all(r.result == COMM_SUCCESS for r in replies.values())
        if not ok and self.fast_read:
            raise BusConfigError(f"fast_read was asked for, but the servos on {self._port.path} do not "
                                 "answer FAST_SYNC_READ (0x8A; XM430 firmware v45 or later does)")
        if not ok:
            self.log("the servos do not answer FAST_SYNC_READ (0x8A; XM430 firmware v45+ does): "
                     "reading with SYNC_READ, one status packet per servo")
        self.fast_read = ok

    def _configure_ram(self, ids: Sequence[int]) -> None:
        for i in ids:
            self.write_register(i, Reg.PROFILE_VELOCITY, self.profile[0])
            self.write_register(i, Reg.PROFILE_ACCELERATION, self.profile[1])
            self.write_register(i, Reg.BUS_WATCHDOG, 0)  # clears an expired watchdog
            self.write_register(i, Reg.BUS_WATCHDOG, self.watchdog_units)

    # -- torque -------------------------------------------------------------------------------
    def torque_on(self) -> BusState:
        """Hold the present pose (goal = present), then torque on, servo by servo."""
        with self._setting_up():
            return self._torque_on()

    def _torque_on(self) -> BusState:
        self._check_running()
        state = self.read_state()
        ticks = self.conv.to_ticks(state.position)
        self._sync_write(Reg.GOAL_POSITION, dict(zip(self.ids, ticks.tolist(), strict=True)))
        self.limiter.reset(self.conv.to_radians(ticks))
        if self.rate is not None:
            self.rate.reset(self.conv.to_radians(ticks))
        self._rate_t = time.monotonic()
        self.torque_is_on = True
        try:
            # servo by servo, torque on takes a round trip each (20 servos: 0.1 s at 2 Mbps,
            # 0.6 s behind a 16 ms USB latency timer): a watchdog armed meanwhile would stop
            # the first servos before the first goals came. Off for the sequence, then armed
            # for all in one packet and read back.
            if self.watchdog_units:
                self._sync_write(Reg.BUS_WATCHDOG, {i: 0 for i in self.ids})
            for i in self.ids:
                self.write_register(i, Reg.TORQUE_ENABLE, 1)
            if self.watchdog_units:
                self._arm_watchdog()
        except BusError as e:
            self._torque_off_best_effort()
            raise SafeStopError(f"torque on failed, torque is off again: {e}") from e
        self._last_contact = self._watchdog_read_at = time.monotonic()
        return state

    def _arm_watchdog(self) -> None:
        """Bus Watchdog = watchdog_units on every servo in one sync write, read back; a servo
        that missed it (or had tripped already: -1) is cleared and armed on its own."""
        self._sync_write(Reg.BUS_WATCHDOG, {i: self.watchdog_units for i in self.ids})
        for i, v in self._read_all(Reg.BUS_WATCHDOG).items():
            if v != self.watchdog_units:
                self.write_register(i, Reg.BUS_WATCHDOG, 0)
                self.write_register(i, Reg.BUS_WATCHDOG, self.watchdog_units)

    def torque_off(self) -> None:
        """Torque off everywhere: broadcast, then each servo confirms (errors raised; each
        confirmation retried for the set-up patience, the broadcast having gone first)."""
        self._broadcast_torque_off()
        self.torque_is_on = False
        with self._setting_up():
            for i in self.ids:
                self.write_register(i, Reg.TORQUE_ENABLE, 0)

    def _broadcast_torque_off(self) -> None:
        reg = self.reg(Reg.TORQUE_ENABLE)
        for _ in range(2):  # twice: no status comes back from a broadcast
            self._port.call(lambda p, ph: ph.writeTxOnly(p, BROADCAST_ID, reg.address, reg.size, [0]),
                            "broadcast torque off")

    def _torque_off_best_effort(self) -> str:
        """Broadcast torque off, then ask each servo once to confirm; never raises."""
        try:
            self._broadcast_torque_off()
        except BusError as e:
            return f"torque off could NOT be sent ({e}); the servos' bus watchdog stops them"
        self.torque_is_on = False
        unconfirmed = []
        for i in self.ids:
            try:
                self._write_once(i, Reg.TORQUE_ENABLE, 0)
            except PortLostError:
                return "torque off broadcast sent; the port failed before servos confirmed"
            except BusError:
                unconfirmed.append(self._label(i))
        if unconfirmed:
            return f"torque off broadcast sent; not confirmed by {', '.join(unconfirmed)}"
        return "torque off confirmed by every servo"

    def _write_once(self, dxl_id: int, name: Reg, value: int) -> None:
        reg = self.reg(name)
        data = list(reg.encode(int(value)))
        self._unicast("write", dxl_id, reg,
                      lambda p, ph: (None, *ph.writeTxRx(p, dxl_id, reg.address, reg.size, data)), tries=1)

    def safe_stop(self, reason: str) -> str:
        """Stop the robot: torque off (best effort); later cycles raise SafeStopError."""
        if self.stopped is None:
            self.stopped = reason
        outcome = self._torque_off_best_effort() if self._port.is_open else \
            "port is gone; torque off could not be sent, the servos' bus watchdog stops them"
        self.log(f"safe stop ({reason}): {outcome}")
        return outcome

    def resume(self) -> None:
        """Clear a safe stop once its cause is fixed; torque stays off until torque_on()."""
        self.stopped = None
        self.budget = ErrorBudget(self.budget.budget_s)

    def _check_running(self) -> None:
        if self.stopped is not None:
            raise SafeStopError(f"bus on {self._port.path} is stopped: {self.stopped}")

    # -- the control cycle -------------------------------------------------------------------
    def read_state(self, before=None, stop_on_alert: bool = True) -> BusState:
        """Sync read of Present Current, Velocity and Position of every servo. A servo
        flagging a hardware error stops the robot (HardwareFaultError) unless not
        `stop_on_alert` (read-only monitoring: see read_hardware_errors)."""
        address, length = self._state_span
        got, alerts = self._sync_read("sync read", address, length, self.ids, "present_current..present_position",
                                      before)
        if alerts and stop_on_alert:
            self._hardware_fault(sorted(alerts))
        cur, vel, pos = self._state_fields(got)
        state = BusState(
            position=self.conv.to_radians(pos),
            velocity=self.conv.velocity_to_rad_s(vel),
            current=self.conv.current_to_amps(cur),
            stamp=time.monotonic(),
            fresh=True,
        )
        self._last = state
        return state

    def _state_fields(self, got: dict[int, bytes]) -> tuple[list[int], list[int], list[int]]:
        """(Present Current, Velocity, Position) register values of every servo, in table
        order, from each one's bytes of the state span."""
        if self._state_struct is not None:
            unpack = self._state_struct.unpack
            rows = [unpack(got[i]) for i in self.ids]
            return [r[0] for r in rows], [r[1] for r in rows], [r[2] for r in rows]
        address, _ = self._state_span

        def field(reg, i):
            d = got[i]
            return reg.decode(d[reg.address - address : reg.end - address])

        regs = [self.reg(Reg.PRESENT_CURRENT), self.reg(Reg.PRESENT_VELOCITY), self.reg(Reg.PRESENT_POSITION)]
        cur, vel, pos = ([field(reg, i) for i in self.ids] for reg in regs)
        return cur, vel, pos

    def write_goals(self, q) -> np.ndarray:
        """Check, clamp, cap and sync-write goals [rad]; returns the ticks sent."""
        job, ticks = self._goal_job(q)
        self._port.call(job, "sync write goal_position")
        self._commit()
        self._last_contact = time.monotonic()
        return ticks

    def _goal_job(self, q):
        """(port job writing the goals, their ticks): checked, clamped, rate-limited,
        step-capped. `_commit()` once the job was sent."""
        self._check_running()
        q = self.conv.check(q)  # NaN / shape -> BusConfigError, nothing sent
        if not self.torque_is_on:
            raise BusError("goals before torque_on(): nothing would hold the robot safely")
        clamped = self.conv.clamp(q)
        self.stats["clamped"] += int(np.count_nonzero(clamped != q))
        now = time.monotonic()
        goal, dt = clamped, 0.0
        if self.rate is not None:
            elapsed = now - self._rate_t
            dt = min(elapsed, self.max_dt)
            # after a pause longer than max_dt the goals stood still: start again from rest
            v_prev = self.rate.v if elapsed <= self.max_dt else np.zeros_like(self.rate.v)
            goal, _, limited = self.rate.propose(clamped, dt, v_prev)
            self.stats["rate_limited"] += limited
        capped = self.limiter.limit(goal)
        self.stats["capped"] += int(np.count_nonzero(capped != goal))
        ticks = self.conv.to_ticks(capped)
        # the caps go on from the unrounded goal: rounding to ticks adds half a tick of
        # noise to each write, never a drift of the velocity
        v = None if self.rate is None else (capped - self.rate.q) / dt if dt > 1e-6 else self.rate.v
        self._pending = (self.conv.to_radians(ticks), capped, v, now)
        self._rearm_watchdog_if_stale()
        return self._sync_write_job(Reg.GOAL_POSITION, dict(zip(self.ids, ticks.tolist(), strict=True))), ticks

    def _commit(self) -> None:
        """The goals of the last job reached the wire: they are where the caps start from."""
        sent, goal, v, t = self._pending
        self.limiter.commit(sent)
        if self.rate is not None:
            self.rate.accept(goal, v)
        self._rate_t = t

    def _rearm_watchdog_if_stale(self) -> None:
        """After a pause longer than the servo watchdog, its goals would be refused
        (sync write has no reply to say so): clear and re-arm it first."""
        if not self.watchdog_units or self._last_contact is None:
            return
        if time.monotonic() - self._last_contact > 0.8 * self.watchdog_units * self.ct.watchdog_unit_s:
            self._sync_write(Reg.BUS_WATCHDOG, {i: 0 for i in self.ids})
            self._sync_write(Reg.BUS_WATCHDOG, {i: self.watchdog_units for i in self.ids})

    def cycle(self, q) -> BusState:
        """One control cycle: write goals, read back. Within the error budget a failed
        read returns the last good state with fresh=False; beyond it: SafeStopError."""
        q = self.conv.check(q)
        self._check_running()
        now = time.monotonic()
        job, ticks = self._goal_job(q)
        try:
            try:
                state = self.read_state(before=job)  # one port job: sync write, then sync read
            finally:
                if job.sent:
                    self._commit()
            self._check_watchdog(state)
        except PortLostError as e:
            self.safe_stop(f"serial port {self._port.path} lost")
            raise SafeStopError(f"serial port {self._port.path} lost mid-run; robot stopped ({e})") from e
        except CommunicationError as e:
            self.stats["failed_cycles"] += 1
            if self.budget.fail(now):
                self.safe_stop(f"no good cycle for {now - self.budget.last_ok:.3f} s")
                raise SafeStopError(
                    f"communication failed for longer than the {self.budget.budget_s:.3f} s error budget "
                    f"({self.budget.failures} failed cycles); robot stopped. Last error: {e}") from e
            self.log(f"cycle failed within the error budget: {e}")
            self._last_contact = time.monotonic()
            last = self._last
            if last is None:
                raise
            return last._replace(fresh=False)
        except ServoStatusError as e:
            if not isinstance(e, HardwareFaultError):
                self.safe_stop(str(e))
            raise
        self.budget.ok(now)
        self.stats["cycles"] += 1
        self._last_contact = time.monotonic()
        return state

    def _check_watchdog(self, state: BusState) -> None:
        """Every `watchdog_check_s`, read Bus Watchdog back. A servo that heard nothing for
        longer than the watchdog (a stall the host's clock did not see: an adapter, a
        starved process) stopped where it stood and refuses every goal since, without a
        reply to say so. Hold it there (goal = present position, the caps going on from
        it) and re-arm it."""
        now = time.monotonic()
        if not self.watchdog_units or now - self._watchdog_read_at < self.watchdog_check_s:
            return
        self._watchdog_read_at = now
        try:
            values = self._read_all(Reg.BUS_WATCHDOG)
        except PortLostError:
            raise
        except CommunicationError:
            return  # asked again at the next check; the cycles' own reads carry the error budget
        tripped = [i for i in self.ids if values[i] != self.watchdog_units]
        if not tripped:
            return
        k = [self.ids.index(i) for i in tripped]
        held = self.limiter.last.copy()
        held[k] = state.position[k]
        ticks = self.conv.to_ticks(held)
        self._sync_write(Reg.BUS_WATCHDOG, {i: 0 for i in tripped})
        self._sync_write(Reg.GOAL_POSITION, {i: int(ticks[j]) for i, j in zip(tripped, k, strict=True)})
        self._sync_write(Reg.BUS_WATCHDOG, {i: self.watchdog_units for i in tripped})
        held[k] = self.conv.to_radians(ticks)[k]
        self.limiter.commit(held)
        if self.rate is not None:
            q, v = self.rate.q.copy(), self.rate.v.copy()
            q[k], v[k] = held[k], 0.0
            self.rate.accept(q, v)
        self.stats["watchdog_trips"] += len(tripped)
        self.log(f"bus watchdog had stopped {', '.join(self._label(i) for i in tripped)} (no instruction "
                 f"for over {self.watchdog_units * self.ct.watchdog_unit_s * 1e3:.0f} ms): held where "
                 "they stood and re-armed")

    # -- hardware errors -------------------------------------------------------------------------
    def read_hardware_errors(self) -> dict[int, int]:
        """{id: Hardware Error Status} for every servo (0 = fine)."""
        return self._read_all(Reg.HARDWARE_ERROR_STATUS)

    def _hardware_fault(self, ids: Sequence[int]) -> None:
        bits = {}
        for i in ids:
            try:
                bits[i] = self.read_register(i, Reg.HARDWARE_ERROR_STATUS)
            except ServoStatusError as e:
                bits[i] = -1 if e.error_byte == 0 else bits.get(i, -1)
            except CommunicationError:
                bits[i] = -1
        faults = {self._label(i): (describe_hardware_error(b) if b >= 0 else "unreadable") for i, b in bits.items()}
        err = HardwareFaultError(faults, bits)
        self.safe_stop(str(err))
        raise err

    def reboot_faulted(self, settle_s: float = 1.0, ids: Iterable[int] | None = None) -> list[int]:
        """Reboot only the servos whose Hardware Error Status is set (or those of `ids`),
        wait for them to answer again, restore their RAM settings. Torque stays off.
        -> rebooted ids. (`reactor bus reboot` on the command line.)"""
        if ids is not None:
            faulted = [self.table.by_id(i).id for i in ids]  # unknown id -> error naming the table's
        else:
            errors = self.read_hardware_errors()
            faulted = [i for i, b in errors.items() if b]
        for i in faulted:
            self._unicast("reboot", i, None, lambda p, ph, i=i: (None, *ph.reboot(p, i)))
        deadline = time.monotonic() + settle_s
        for i in faulted:
            while True:
                try:
                    self.ping(i, tries=1)
                    break
                except CommunicationError:
                    if time.monotonic() > deadline:
                        raise
                    time.sleep(0.02)
        self._configure_ram(faulted)
        if faulted:
            self.log("rebooted " + ", ".join(self._label(i) for i in faulted))
        self.stopped = None
        self.torque_is_on = False
        return faulted
