"""The bus tools a user reaches for after a fault or on new hardware: `reactor bus
reboot`, `reactor bus calibrate` (zero offsets stored outside the repository and used by
the dynamixel sink), the USB latency-timer check, and messages naming commands."""

from __future__ import annotations

import numpy as np
import pytest

from controller import cli
from controller.bus import calibration
from controller.bus.conversion import Converter
from controller.bus.errors import BusConfigError, HardwareFaultError
from controller.bus.usb_latency import check
from controller.virtual_robot import virtual_robot
from dynamixel.control_table import Reg
from dynamixel.protocol import HardwareError
from dynamixel.servo_table import demo_table
from sim.dxl import VirtualBus, VirtualChain


def main(argv):
    return cli.main(["bus", *argv])


@pytest.fixture
def op3_chain(monkeypatch):
    """Four servos of a robot "op3" (the whole 20 would only slow the test on a busy machine)."""
    import retarget.robots as robots

    table = demo_table(range(1, 5))
    monkeypatch.setattr(robots, "load_servo_table", lambda name: table)
    rng = np.random.default_rng(0)
    positions = {i: int(2048 + rng.integers(-60, 60)) for i in table.ids}
    chain = VirtualChain(table.ids, positions=positions)
    with VirtualBus(chain) as link:
        yield table, chain, link, positions


def test_calibrate_stores_offsets_outside_the_repo_that_make_the_pose_read_zero(op3_chain, tmp_path, monkeypatch,
                                                                                capsys):
    table, chain, link, positions = op3_chain
    monkeypatch.setenv("REACTOR_CONFIG_DIR", str(tmp_path / "cfg"))
    assert main(["calibrate", "--port", link.path, "--robot", "op3", "--latency-ms", "16", "--readings", "3"]) == 0
    path = tmp_path / "cfg" / "calibration" / "op3.json"
    assert f"wrote {path}" in capsys.readouterr().out
    offsets = calibration.load("op3")
    assert set(offsets) == set(table.joints)
    calibrated = calibration.apply(table, offsets)
    q = Converter(calibrated).to_radians([positions[i] for i in table.ids])
    assert np.abs(q).max() < 1e-5  # the measured pose now reads 0 rad
    assert all(s.get(Reg.TORQUE_ENABLE) == 0 for s in chain.servos.values())  # nothing written
    assert calibration.load("humanoid") is None


def test_a_broken_calibration_file_is_an_error_naming_it(tmp_path, monkeypatch):
    monkeypatch.setenv("REACTOR_CONFIG_DIR", str(tmp_path))
    p = calibration.calibration_path("op3")
    p.parent.mkdir(parents=True)
    p.write_text('{"format": "reactor-servo-calibration", "robot": "op3", "zero_offset_rad": {"r_sho_pitch": 9}}')
    with pytest.raises(BusConfigError, match=r"op3.json: zero offsets .*within \+-pi"):
        calibration.load("op3")
    p.write_text("{")
    with pytest.raises(BusConfigError, match=r"op3.json: unreadable calibration .*reactor bus calibrate"):
        calibration.load("op3")


def test_reboot_clears_a_hardware_error_and_the_fault_message_names_the_command(op3_chain, capsys):
    import time

    table, chain, link, _ = op3_chain
    chain.inject(3, HardwareError.OVERLOAD, time.perf_counter())
    from controller.bus.driver import DynamixelBus

    with DynamixelBus(link.path, 2_000_000, table, latency_ms=16.0) as bus:
        bus.configure()
        with pytest.raises(HardwareFaultError, match=r"reactor bus reboot --port PORT --robot ROBOT"):
            bus.torque_on()
    assert main(["reboot", "--port", link.path, "--robot", "op3", "--latency-ms", "16"]) == 0
    out = capsys.readouterr().out
    assert "rebooted 1 servo(s): servo 3 (j3)" in out
    assert chain.servos[3].get(Reg.HARDWARE_ERROR_STATUS) == 0


def test_takeover_refusal_names_the_flag():
    table = demo_table(range(1, 3))
    with virtual_robot(table, latency_ms=16.0) as (chain, _, bus):
        chain.servos[1]._set(Reg.TORQUE_ENABLE, 1)
        with pytest.raises(BusConfigError, match="reactor run --takeover"):
            bus.configure()


def test_usb_latency_timer_warns_with_the_fix_and_the_reachable_rate(tmp_path):
    (tmp_path / "ttyUSB7").mkdir()
    (tmp_path / "ttyUSB7" / "latency_timer").write_text("16\n")
    c = check("/dev/ttyUSB7", wire_ms=2.0, sysfs=tmp_path)
    assert c.timer_ms == 16 and c.reachable_hz == pytest.approx(1000 / 18, abs=0.1)
    assert "latency timer is 16 ms" in c.warning and "at most 56 Hz" in c.warning
    assert f"echo 1 | sudo tee {tmp_path}/ttyUSB7/latency_timer" in c.warning
    (tmp_path / "ttyUSB7" / "latency_timer").write_text("1\n")
    assert check("/dev/ttyUSB7", 2.0, tmp_path).warning is None
    assert check("/dev/pts/99", 2.0, tmp_path) == ("99", None, None, None)  # a pty: no timer


def test_the_driver_checks_the_timer_when_it_opens(tmp_path, monkeypatch):
    import os

    import controller.bus.usb_latency as ul

    table = demo_table(range(1, 3))
    chain = VirtualChain(table.ids)
    with VirtualBus(chain) as link:
        tty = os.path.basename(os.path.realpath(link.path))
        (tmp_path / tty).mkdir()
        (tmp_path / tty / "latency_timer").write_text("16\n")
        monkeypatch.setattr(ul, "SYSFS_USB_SERIAL", tmp_path)
        logged = []
        from controller.bus.driver import DynamixelBus

        with DynamixelBus(link.path, 2_000_000, table, latency_ms=1.0, log=logged.append) as bus:
            assert bus.stats["usb_latency_timer_ms"] == 16 and bus.stats["usb_reachable_hz"] < 63
            assert bus._port.port.latency_ms == 16.0  # reply timeouts armed for the real timer
            bus.check_models()
        assert any("latency timer is 16 ms" in m and "sudo tee" in m for m in logged)
