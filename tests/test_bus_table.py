"""Servo tables and conversions: validation errors name the bad value."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from controller.bus import BusConfigError, ServoRecord, ServoTable, load_servo_table
from controller.bus.control_table import Reg, control_table_for
from controller.bus.conversion import Converter


def rec(i, joint=None, **kw):
    base = dict(joint=joint or f"j{i}", id=i, model="XM430-W350", direction=1, zero_offset=0.0, lower=-1.0, upper=1.0)
    base.update(kw)
    return ServoRecord(**base)


def test_duplicate_ids_are_refused():
    with pytest.raises(BusConfigError, match="duplicate servo id 3: joints 'a' and 'b'"):
        ServoTable([rec(3, "a"), rec(3, "b")])


def test_unknown_model_lists_the_known_ones():
    with pytest.raises(BusConfigError, match=r"unknown servo model 'MX-28'; known models are: XM430-W350 \(1020\)"):
        ServoTable([rec(1, model="MX-28")])


@pytest.mark.parametrize(
    ("kw", "msg"),
    [
        (dict(direction=2), "direction 2 must be"),
        (dict(zero_offset=math.nan), "zero_offset nan must be a finite"),
        (dict(lower=1.0, upper=-1.0), r"joint limits \[1.0, -1.0\] rad are empty"),
        (dict(id=300), "servo id 300 is not an integer in 0..252"),
    ],
)
def test_bad_records(kw, msg):
    with pytest.raises(BusConfigError, match=msg):
        ServoTable([rec(1, **kw)])


def test_from_robot_uses_the_description_contract():
    robot = SimpleNamespace(
        name="toy",
        joint_names=["b", "a"],
        joint_limits=np.array([[-0.5, 0.5], [-1.0, 2.0]]),
        servos=[SimpleNamespace(joint="a", id=7, model="XM430-W350", direction=-1, zero_offset=0.02),
                SimpleNamespace(joint="b", id=3, model=1020, direction=1, zero_offset=0.0)],
    )
    t = ServoTable.from_robot(robot)
    assert t.joints == ("b", "a") and t.ids == (3, 7)  # robot joint order
    assert t.by_id(7) == ServoRecord("a", 7, "XM430-W350", -1, 0.02, -1.0, 2.0)


def test_op3_table_from_the_robot_description():
    t = load_servo_table("op3")
    assert len(t) == 20 and t.by_id(1).joint == "r_sho_pitch" and t.by_id(20).joint == "head_tilt"
    assert all(control_table_for(r.model).model_number == 1020 for r in t)


def test_conversion_round_trip_with_direction_and_offset():
    t = ServoTable([rec(1, direction=-1, zero_offset=0.1), rec(2)])
    c = Converter(t)
    q = np.array([0.3, -0.7])
    ticks = c.to_ticks(q)
    assert ticks[0] == round(2048 - (0.3 - 0.1) * 4096 / (2 * np.pi))
    assert np.allclose(c.to_radians(ticks), q, atol=2 * np.pi / 4096)
    assert np.all(c.to_ticks(np.array([5.0, -5.0])) == [c.tick_min[0], c.tick_min[1]])


def test_limits_beyond_one_turn_are_refused():
    with pytest.raises(BusConfigError, match="fall outside one servo turn"):
        Converter(ServoTable([rec(1, lower=-4.0, upper=4.0)]))


def test_the_control_table_data_is_consistent():
    # the driver and the chain both read addresses from sim/dxl/xm430_w350.json
    ct = control_table_for("XM430-W350")
    assert ct.source.name == "xm430_w350.json" and control_table_for(1020) is ct
    regs = sorted(ct.registers.values(), key=lambda r: r.address)
    assert all(a.end <= b.address for a, b in zip(regs, regs[1:], strict=False))  # no overlaps
    assert all(r.size in (1, 2, 4) and r.in_range(r.default) for r in regs)
    assert ct[Reg.TORQUE_ENABLE].address == ct.eeprom_end and not ct[Reg.TORQUE_ENABLE].eeprom
