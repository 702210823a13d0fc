"""Every driver operation through the real dynamixel-sdk against the virtual chain."""

import os
import signal

import numpy as np
import pytest

from controller.bus import BusConfigError, DynamixelBus
from controller.virtual_robot import virtual_robot
from dynamixel.control_table import Reg
from dynamixel.protocol import HardwareError
from dynamixel.servo_table import demo_table
from retarget.robots import load_servo_table
from sim.dxl import VirtualBus, VirtualChain


@pytest.fixture
def robot():
    table = demo_table(range(1, 5))
    # the per-cycle step cap alone (the wall-clock caps: tests/test_bus_rate.py)
    with virtual_robot(table, max_step=0.2, max_velocity=None) as (chain, link, bus):
        yield table, chain, bus


def ticks_of(chain, name):
    return [s.get(name) for _, s in sorted(chain.servos.items())]


def test_scan_broadcast_and_by_id(robot):
    table, chain, bus = robot
    assert bus.scan() == {i: 1020 for i in table.ids}
    assert bus.scan([2, 3, 9]) == {2: 1020, 3: 1020}


def test_check_models_names_missing_and_wrong_servos(robot):
    table, chain, bus = robot
    assert bus.check_models() == {i: 1020 for i in table.ids}
    chain.servos[2]._set(Reg.MODEL_NUMBER, 1060)
    chain.faults.set_offline(4)
    with pytest.raises(BusConfigError) as e:
        bus.check_models()
    assert "not answering: servo 4 (j4)" in str(e.value)
    assert "servo 2 (j2) is model 1060, the table says XM430-W350 (1020)" in str(e.value)


def test_configure_writes_mode_delay_limits_watchdog(robot):
    table, chain, bus = robot
    bus.configure()
    assert ticks_of(chain, Reg.OPERATING_MODE) == [3] * 4
    assert ticks_of(chain, Reg.RETURN_DELAY_TIME) == [1] * 4
    assert ticks_of(chain, Reg.MIN_POSITION_LIMIT) == bus.conv.tick_min.tolist()
    assert ticks_of(chain, Reg.MAX_POSITION_LIMIT) == bus.conv.tick_max.tolist()
    assert ticks_of(chain, Reg.BUS_WATCHDOG) == [5] * 4  # 100 ms in 20 ms units
    # +-1.5 rad about the centre is +-978 ticks, shifted by zero offsets of up to 0.02 rad (13 ticks)
    half = 1.5 * 4096 / (2 * np.pi)
    assert np.all(np.abs(bus.conv.tick_min - (2048 - half)) <= 14)
    assert np.all(np.abs(bus.conv.tick_max - (2048 + half)) <= 14)


def test_configure_refuses_a_live_robot_unless_takeover(robot):
    table, chain, bus = robot
    chain.servos[3]._set(Reg.TORQUE_ENABLE, 1)
    with pytest.raises(BusConfigError, match=r"torque is already on at start-up for servo 3 \(j3\)"):
        bus.configure()
    bus.configure(takeover=True)
    assert ticks_of(chain, Reg.TORQUE_ENABLE) == [0] * 4


def test_move_and_read_back_with_direction_and_offset(robot):
    table, chain, bus = robot
    bus.configure()
    bus.torque_on()
    assert ticks_of(chain, Reg.TORQUE_ENABLE) == [1] * 4
    goal = np.array([0.3, -0.3, 0.5, 0.0])
    for _ in range(200):
        state = bus.cycle(goal)
        if np.allclose(state.position, goal, atol=2e-3):
            break
    assert state.fresh and np.allclose(state.position, goal, atol=2e-3)
    for r, t in zip(table, ticks_of(chain, Reg.GOAL_POSITION), strict=True):
        expected = 2048 + r.direction * (goal[table.ids.index(r.id)] - r.zero_offset) * 4096 / (2 * np.pi)
        assert abs(t - expected) <= 0.5
    assert state.velocity.shape == state.current.shape == (4,)
    bus.torque_off()
    assert ticks_of(chain, Reg.TORQUE_ENABLE) == [0] * 4


def test_goals_are_clamped_and_step_capped(robot):
    table, chain, bus = robot
    bus.configure()
    bus.torque_on()
    start = bus.read_state().position
    sent = bus.write_goals(np.array([10.0, -10.0, 0.05, 0.0]))
    q_sent = bus.conv.to_radians(sent)
    assert np.all(np.abs(q_sent - start) <= 0.2 + 1e-3)  # max_step
    for _ in range(30):
        sent = bus.write_goals(np.array([10.0, -10.0, 0.05, 0.0]))
    assert sent[0] == bus.conv.tick_max[0] if table[0].direction > 0 else bus.conv.tick_min[0]
    assert bus.stats["clamped"] > 0 and bus.stats["capped"] > 0


def test_nan_goal_is_refused_and_nothing_moves(robot):
    table, chain, bus = robot
    bus.configure()
    bus.torque_on()
    before = [len(s.goal_writes) for s in chain.servos.values()]
    with pytest.raises(BusConfigError, match=r"goal for servo 3 \(j3\) is nan; goals must be finite"):
        bus.cycle([0.0, 0.0, float("nan"), 0.0])
    with pytest.raises(BusConfigError, match=r"shape \(3,\); expected \(4,\)"):
        bus.cycle([0.0, 0.0, 0.0])
    assert [len(s.goal_writes) for s in chain.servos.values()] == before


def test_reboot_only_the_faulted_servo(robot):
    table, chain, bus = robot
    bus.configure()
    chain.inject(2, HardwareError.OVERLOAD, 0.0)
    assert bus.read_hardware_errors() == {1: 0, 2: HardwareError.OVERLOAD, 3: 0, 4: 0}
    assert bus.reboot_faulted() == [2]
    assert [s.reboots for _, s in sorted(chain.servos.items())] == [0, 1, 0, 0]
    assert bus.read_hardware_errors() == {1: 0, 2: 0, 3: 0, 4: 0}
    assert chain.servos[2].get(Reg.BUS_WATCHDOG) == 5  # RAM settings restored


def test_close_turns_torque_off():
    table = demo_table(range(1, 4))
    with virtual_robot(table) as (chain, link, bus):
        bus.configure()
        bus.torque_on()
        assert ticks_of(chain, Reg.TORQUE_ENABLE) == [1] * 3
    assert ticks_of(chain, Reg.TORQUE_ENABLE) == [0] * 3


@pytest.mark.parametrize(("sig", "exc"), [(signal.SIGTERM, SystemExit), (signal.SIGINT, KeyboardInterrupt)])
def test_signals_turn_torque_off_then_exit(robot, sig, exc):
    table, chain, bus = robot
    bus.configure()
    bus.torque_on()
    with pytest.raises(exc) as e, bus.stop_on_signals():
        os.kill(os.getpid(), sig)
        for _ in range(100):
            bus.cycle(np.zeros(4))
    if exc is SystemExit:
        assert e.value.code == 128 + sig
    assert ticks_of(chain, Reg.TORQUE_ENABLE) == [0] * 4
    assert bus.stopped == f"received {signal.Signals(sig).name}"
    assert signal.getsignal(sig) is not None  # the previous handler is back


def test_bad_baud_and_unreachable_port():
    table = demo_table(range(1, 3))
    with pytest.raises(BusConfigError, match=r"baud rate 1234 is not accepted .* 2000000"):
        DynamixelBus("/dev/null", 1234, table)
    with pytest.raises(BusConfigError, match="cannot open port '/dev/does-not-exist'"):
        DynamixelBus("/dev/does-not-exist", 2_000_000, table).open()


def test_a_virtual_op3_scans_configures_moves_and_reads():
    table = load_servo_table("op3")
    assert table.ids == tuple(range(1, 21))
    chain = VirtualChain(table.ids)
    with VirtualBus(chain, baud=2_000_000) as link, \
            DynamixelBus(link.path, 2_000_000, table, latency_ms=10.0) as bus:  # slack for a busy CPU
        assert bus.scan() == {i: 1020 for i in range(1, 21)}
        bus.check_models()
        bus.configure()
        bus.torque_on()
        goal = np.clip(np.full(20, 0.2), bus.conv.lower, bus.conv.upper)
        for _ in range(100):
            state = bus.cycle(goal)
        assert np.allclose(state.position, goal, atol=2e-3)


def test_port_is_exclusive_and_busy_flag_is_cleared(robot):
    table, chain, bus = robot
    with pytest.raises(BusConfigError, match="another program or DynamixelBus holds it"):
        DynamixelBus(bus.port_path, 2_000_000, table).open()
    # SDK pitfall: a Tx-only call leaves is_using set (every later call: PORT_BUSY); its unread
    # reply then lands late, and the SDK would take it as the answer to the ping: the driver does not
    address = chain.servos[1].table[Reg.LED].address
    bus._port.call(lambda p, ph: ph.syncReadTx(p, address, 1, [1], 1, False))
    assert not bus._port.port.is_using
    assert bus.ping(1) == 1020  # the stale LED reply is refused by its shape, the ping retried


def test_a_bus_left_open_turns_torque_off_at_exit_without_an_error():
    """A program (or a failed test) that never closes its bus: the atexit close runs after
    concurrent.futures has shut its threads down; it must still turn torque off, quietly."""
    import subprocess
    import sys

    script = """
import atexit
from controller.bus import DynamixelBus
from dynamixel.control_table import Reg
from dynamixel.servo_table import demo_table
from sim.dxl import VirtualBus, VirtualChain

chain = VirtualChain([1, 2, 3])
# registered first, so it runs last: after the bus's own atexit close
atexit.register(lambda: print("torque at exit:", [s.get(Reg.TORQUE_ENABLE) for s in chain.servos.values()]))
link = VirtualBus(chain).__enter__()
bus = DynamixelBus(link.path, 2_000_000, demo_table([1, 2, 3]), latency_ms=5.0).open()
bus.configure()
bus.torque_on()
print("torque on:", [s.get(Reg.TORQUE_ENABLE) for s in chain.servos.values()], flush=True)
"""
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "torque on: [1, 1, 1]" in r.stdout and "torque at exit: [0, 0, 0]" in r.stdout, (r.stdout, r.stderr)
    assert "Traceback" not in r.stderr and "cannot schedule new futures" not in r.stderr, r.stderr[-2000:]
