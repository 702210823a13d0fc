"""Servo tables and conversions: validation errors name the bad value."""

import json
import math
import re

import numpy as np
import pytest

from controller.bus import BusConfigError
from controller.bus.conversion import Converter
from dynamixel import DynamixelError, ServoRecord, ServoTable, read_servo_table
from dynamixel.control_table import Reg, load_control_table
from retarget.errors import RetargetError
from retarget.robots import load_robot, load_servo_table


def rec(i, joint=None, **kw):
    base = dict(joint=joint or f"j{i}", id=i, model="XM430-W350", direction=1, zero_offset=0.0, lower=-1.0, upper=1.0)
    base.update(kw)
    return ServoRecord(**base)


def test_duplicate_ids_are_refused():
    with pytest.raises(DynamixelError, match="duplicate servo id 3: joints 'a' and 'b'"):
        ServoTable([rec(3, "a"), rec(3, "b")])


def test_unknown_model_lists_the_known_ones():
    with pytest.raises(DynamixelError, match=r"unknown servo model 'MX-28'; known models are: XM430-W350 \(1020\)"):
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
    with pytest.raises(DynamixelError, match=msg):
        ServoTable([rec(1, **kw)])


def _servos_json(tmp_path, servos):
    path = tmp_path / "servos.json"
    path.write_text(json.dumps({"servos": servos}))
    return path


def test_read_servo_table_takes_limits_and_order_from_the_robot(tmp_path):
    path = _servos_json(tmp_path, [
        {"joint": "a", "id": 7, "model": "XM430-W350", "direction": -1, "zero_offset": 0.02},
        {"joint": "b", "id": 3, "model": 1020, "direction": 1, "zero_offset": 0.0},
    ])
    t = read_servo_table(path, ["b", "a"], np.array([[-0.5, 0.5], [-1.0, 2.0]]))
    assert t.joints == ("b", "a") and t.ids == (3, 7)  # robot joint order
    assert t.by_id(7) == ServoRecord("a", 7, "XM430-W350", -1, 0.02, -1.0, 2.0)


@pytest.mark.parametrize(
    ("entry", "msg"),
    [
        ({"joint": "zz", "id": 1}, r"servo id 1 drives unknown joint 'zz'; joints are: a"),
        ({"id": "1"}, r"servo id '1' is not an integer in 0..252"),
        ({"id": True}, r"servo id True is not an integer"),
        ({"direction": True}, r"direction True must be \+1 or -1"),
        ({"zero_offset": "0.1"}, r"zero_offset '0.1' must be a finite number"),
        ({"model": "AX-12"}, r"unknown servo model 'AX-12'"),
        ({"direction": None, "id": 2}, r"direction None must be"),
    ],
)
def test_read_servo_table_names_the_file_and_the_bad_value(tmp_path, entry, msg):
    servo = {"joint": "a", "id": 1, "model": "XM430-W350", "direction": 1, "zero_offset": 0.0} | entry
    path = _servos_json(tmp_path, [servo])
    with pytest.raises(DynamixelError, match=re.escape(str(path)) + ": .*" + msg):
        read_servo_table(path, ["a"], [(-1.0, 1.0)])


def test_read_servo_table_refuses_truncated_and_incomplete_files(tmp_path):
    path = tmp_path / "servos.json"
    path.write_text('{"servos": [{"joint": "a", "id": 1')
    with pytest.raises(DynamixelError, match="servos.json: malformed servo table"):
        read_servo_table(path, ["a"], [(-1.0, 1.0)])
    path = _servos_json(tmp_path, [{"joint": "a", "id": 1}])
    with pytest.raises(DynamixelError, match=r"lacks \['model', 'direction', 'zero_offset'\]"):
        read_servo_table(path, ["a"], [(-1.0, 1.0)])
    path = _servos_json(tmp_path, [])
    with pytest.raises(DynamixelError, match="servo table is empty"):
        read_servo_table(path, ["a"], [(-1.0, 1.0)])


def test_a_robot_without_servos_has_no_table():
    assert load_robot("humanoid").servos is None
    with pytest.raises(RetargetError, match="robot 'humanoid' has no servo table .*robots with one: op3"):
        load_servo_table("humanoid")


def test_op3_table_from_the_robot_description():
    t = load_servo_table("op3")
    assert len(t) == 20 and t.by_id(1).joint == "r_sho_pitch" and t.by_id(20).joint == "head_tilt"
    assert all(load_control_table(r.model).model_number == 1020 for r in t)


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
    # the driver and the chain both read addresses from dynamixel/xm430_w350.json
    ct = load_control_table("XM430-W350")
    assert ct.source.name == "xm430_w350.json" and load_control_table(1020) is ct
    regs = sorted(ct.registers.values(), key=lambda r: r.address)
    assert all(a.end <= b.address for a, b in zip(regs, regs[1:], strict=False))  # no overlaps
    assert all(r.size in (1, 2, 4) and r.in_range(r.default) for r in regs)
    assert ct[Reg.TORQUE_ENABLE].address == ct.eeprom_end and not ct[Reg.TORQUE_ENABLE].eeprom
