"""A servo model's control table, loaded from its data file (one JSON per model).

The JSON files next to this module are the single source of register addresses for
the whole project: the bus driver and the virtual chain both read them here, so no
address is written anywhere else.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from enum import StrEnum
from functools import cache
from pathlib import Path
from types import SimpleNamespace

from dynamixel.errors import DynamixelError

DATA_DIR = Path(__file__).resolve().parent


class Reg(StrEnum):
    """Register names (the keys of the control-table JSON); addresses live in the JSON."""

    MODEL_NUMBER = "model_number"
    MODEL_INFORMATION = "model_information"
    FIRMWARE_VERSION = "firmware_version"
    ID = "id"
    BAUD_RATE = "baud_rate"
    RETURN_DELAY_TIME = "return_delay_time"
    DRIVE_MODE = "drive_mode"
    OPERATING_MODE = "operating_mode"
    SECONDARY_ID = "secondary_id"
    PROTOCOL_TYPE = "protocol_type"
    HOMING_OFFSET = "homing_offset"
    MOVING_THRESHOLD = "moving_threshold"
    TEMPERATURE_LIMIT = "temperature_limit"
    MAX_VOLTAGE_LIMIT = "max_voltage_limit"
    MIN_VOLTAGE_LIMIT = "min_voltage_limit"
    PWM_LIMIT = "pwm_limit"
    CURRENT_LIMIT = "current_limit"
    VELOCITY_LIMIT = "velocity_limit"
    MAX_POSITION_LIMIT = "max_position_limit"
    MIN_POSITION_LIMIT = "min_position_limit"
    SHUTDOWN = "shutdown"
    TORQUE_ENABLE = "torque_enable"
    LED = "led"
    STATUS_RETURN_LEVEL = "status_return_level"
    REGISTERED_INSTRUCTION = "registered_instruction"
    HARDWARE_ERROR_STATUS = "hardware_error_status"
    VELOCITY_I_GAIN = "velocity_i_gain"
    VELOCITY_P_GAIN = "velocity_p_gain"
    POSITION_D_GAIN = "position_d_gain"
    POSITION_I_GAIN = "position_i_gain"
    POSITION_P_GAIN = "position_p_gain"
    FEEDFORWARD_2ND_GAIN = "feedforward_2nd_gain"
    FEEDFORWARD_1ST_GAIN = "feedforward_1st_gain"
    BUS_WATCHDOG = "bus_watchdog"
    GOAL_PWM = "goal_pwm"
    GOAL_CURRENT = "goal_current"
    GOAL_VELOCITY = "goal_velocity"
    PROFILE_ACCELERATION = "profile_acceleration"
    PROFILE_VELOCITY = "profile_velocity"
    GOAL_POSITION = "goal_position"
    REALTIME_TICK = "realtime_tick"
    MOVING = "moving"
    MOVING_STATUS = "moving_status"
    PRESENT_PWM = "present_pwm"
    PRESENT_CURRENT = "present_current"
    PRESENT_VELOCITY = "present_velocity"
    PRESENT_POSITION = "present_position"
    VELOCITY_TRAJECTORY = "velocity_trajectory"
    POSITION_TRAJECTORY = "position_trajectory"
    PRESENT_INPUT_VOLTAGE = "present_input_voltage"
    PRESENT_TEMPERATURE = "present_temperature"


def register_names() -> SimpleNamespace:
    """Reg's members (the same objects) as attributes of a plain namespace. On Python 3.11
    `Reg.X` goes through the enum's metaclass, ~0.1-0.3 us a use; the virtual servo names
    registers hundreds of times per bus cycle and uses this instead."""
    return SimpleNamespace(**{m.name: m for m in Reg})


@dataclass(frozen=True)
class Register:
    """One control-table entry: where it is, how wide, who may write it."""

    name: Reg
    address: int
    size: int  # [bytes], little-endian on the wire
    writable: bool
    eeprom: bool  # EEPROM area: writable only with torque off
    default: int
    signed: bool = False
    min: int | None = None
    max: int | None = None
    choices: tuple[int, ...] | None = None
    end: int = field(init=False)  # first address after this register

    def __post_init__(self) -> None:
        object.__setattr__(self, "end", self.address + self.size)

    def encode(self, value: int) -> bytes:
        return int(value).to_bytes(self.size, "little", signed=self.signed)

    def decode(self, raw: bytes | bytearray) -> int:
        return int.from_bytes(bytes(raw[: self.size]), "little", signed=self.signed)

    def from_unsigned(self, value: int) -> int:
        """The SDK hands back unsigned words; reinterpret per this register's sign."""
        return self.decode(int(value).to_bytes(self.size, "little", signed=False))

    def in_range(self, value: int) -> bool:
        if self.choices is not None:
            return value in self.choices
        lo = self.min if self.min is not None else -(2 ** (8 * self.size)) if self.signed else 0
        hi = self.max if self.max is not None else 2 ** (8 * self.size) - 1
        return lo <= value <= hi


@dataclass(frozen=True)
class ControlTable:
    """Every register of one servo model, by name, plus the model's constants."""

    model: str
    model_number: int
    firmware_version: int
    ticks_per_revolution: int
    center_tick: int
    eeprom_end: int
    no_load_speed_rpm: float
    velocity_unit_rpm: float  # Profile/Present Velocity [rev/min] per unit
    acceleration_unit_rpm2: float  # Profile Acceleration [rev/min^2] per unit
    current_unit_a: float  # Present/Goal Current [A] per unit
    return_delay_unit_s: float  # Return Delay Time [s] per unit
    watchdog_unit_s: float  # Bus Watchdog [s] per unit
    position_control_mode: int  # Operating Mode value for position control
    registers: dict[Reg, Register]
    source: Path
    _overlap_cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __getitem__(self, name: Reg) -> Register:
        return self.registers[name]

    @property
    def size(self) -> int:
        """Bytes of memory the table spans (the last register's end)."""
        return max(r.end for r in self.registers.values())

    def span(self, first: Reg, last: Reg) -> tuple[int, int]:
        """(address, length) of the contiguous block from `first` through `last`."""
        a, b = self.registers[first], self.registers[last]
        if b.end <= a.address:
            raise DynamixelError(f"register span {first}..{last} is empty in {self.source.name}")
        return a.address, b.end - a.address

    def overlapping(self, address: int, length: int) -> tuple[Register, ...]:
        """Registers touched by the byte range [address, address + length)."""
        key = (address, length)
        hit = self._overlap_cache.get(key)
        if hit is None:
            hit = tuple(r for r in self.registers.values() if r.address < address + length and r.end > address)
            self._overlap_cache[key] = hit
        return hit


@cache
def _data_files() -> dict[str, Path]:
    """Model name -> its data file; every JSON in this folder is one model's table."""
    out = {}
    for path in sorted(DATA_DIR.glob("*.json")):
        try:
            out[str(json.loads(path.read_text())["model"])] = path
        except (OSError, KeyError, TypeError, json.JSONDecodeError) as e:
            raise DynamixelError(f"{path}: not a control table ({type(e).__name__}: {e})") from None
    return out


def known_models() -> dict[str, int]:
    """Supported model names and their model numbers."""
    return {name: _read(path).model_number for name, path in _data_files().items()}


def load_control_table(model: str | int = "XM430-W350") -> ControlTable:
    """The table of a model, by name ('XM430-W350'), file stem ('xm430_w350') or model
    number (1020, also as text); one shared object per model."""
    for name, path in _data_files().items():
        table = _read(path)
        if model in (name, table.model_number) or str(model) in (path.stem, str(table.model_number)):
            return table
    raise DynamixelError(f"unknown servo model {model!r}; known models are: "
                         + ", ".join(f"{n} ({k})" for n, k in known_models().items()))


@cache
def _read(path: Path) -> ControlTable:
    raw = json.loads(path.read_text())
    eeprom_end = int(raw["eeprom_end"])
    regs: dict[Reg, Register] = {}
    for key, spec in raw["registers"].items():
        try:
            name = Reg(key)
        except ValueError:
            raise DynamixelError(f"{path.name}: unknown register name {key!r}") from None
        regs[name] = Register(
            name=name,
            address=int(spec["address"]),
            size=int(spec["size"]),
            writable=spec["access"] == "RW",
            eeprom=int(spec["address"]) < eeprom_end,
            default=int(spec["default"]),
            signed=bool(spec.get("signed", False)),
            min=spec.get("min"),
            max=spec.get("max"),
            choices=tuple(spec["choices"]) if "choices" in spec else None,
        )
    missing = set(Reg) - set(regs)
    if missing:
        raise DynamixelError(f"{path.name}: registers missing: {sorted(missing)}")
    return ControlTable(
        model=raw["model"],
        model_number=int(raw["model_number"]),
        firmware_version=int(raw["firmware_version"]),
        ticks_per_revolution=int(raw["ticks_per_revolution"]),
        center_tick=int(raw["center_tick"]),
        eeprom_end=eeprom_end,
        no_load_speed_rpm=float(raw["no_load_speed_rpm"]),
        velocity_unit_rpm=float(raw["velocity_unit_rpm"]),
        acceleration_unit_rpm2=float(raw["acceleration_unit_rpm2"]),
        current_unit_a=float(raw["current_unit_a"]),
        return_delay_unit_s=float(raw["return_delay_unit_s"]),
        watchdog_unit_s=float(raw["watchdog_unit_s"]),
        position_control_mode=int(raw["position_control_mode"]),
        registers=regs,
        source=path,
    )
