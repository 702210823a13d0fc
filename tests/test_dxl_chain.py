"""The virtual chain through the real dynamixel-sdk over a pty: every instruction,
the XM430-W350 rules, fault injection and wire timing."""

import time

import pytest
from dynamixel_sdk import (
    COMM_RX_CORRUPT,
    COMM_RX_TIMEOUT,
    COMM_SUCCESS,
    GroupBulkRead,
    GroupBulkWrite,
    GroupSyncRead,
    GroupSyncWrite,
    PacketHandler,
    PortHandler,
)

from dynamixel.control_table import Reg, load_control_table
from dynamixel.protocol import ALERT_BIT, HardwareError, StatusError
from sim.dxl import Fault, VirtualBus, VirtualChain
from sim.dxl.remote import ChainProcess
from sim.errors import SimError

T = load_control_table()
A = {name: T[name].address for name in Reg}  # addresses from the data file, never typed in


@pytest.fixture(scope="module")
def chain_process():
    with ChainProcess() as proc:
        yield proc


@pytest.fixture
def sdk(chain_process):
    # The chain answers from its own process (sim.dxl.remote), so nothing in this one (a
    # cyclic-GC pass over the large heap late in a full suite, a busy thread) can stall a
    # reply past the SDK's 34 ms timeout; `chain` runs its calls there.
    chain = chain_process.new_chain([1, 2, 3], return_delay=0)
    port = PortHandler(chain.path)
    assert port.openPort() and port.setBaudRate(2_000_000)
    yield chain, port, PacketHandler(2.0)
    port.closePort()


def test_ping_and_broadcast_ping(sdk):
    chain, port, ph = sdk
    assert ph.ping(port, 2) == (1020, COMM_SUCCESS, 0)
    found, result = ph.broadcastPing(port)
    assert result == COMM_SUCCESS and sorted(found) == [1, 2, 3]
    assert ph.ping(port, 9)[1] == COMM_RX_TIMEOUT


def test_read_write_and_sign(sdk):
    chain, port, ph = sdk
    assert ph.read2ByteTxRx(port, 1, A[Reg.MODEL_NUMBER]) == (1020, COMM_SUCCESS, 0)
    assert ph.write4ByteTxRx(port, 1, A[Reg.HOMING_OFFSET], (-5) & 0xFFFFFFFF) == (COMM_SUCCESS, 0)
    assert chain.servos[1].get(Reg.HOMING_OFFSET) == -5


def test_eeprom_is_locked_while_torque_is_on(sdk):
    chain, port, ph = sdk
    assert ph.write1ByteTxRx(port, 1, A[Reg.TORQUE_ENABLE], 1) == (COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 1, A[Reg.RETURN_DELAY_TIME], 5) == (COMM_SUCCESS, StatusError.ACCESS)
    assert ph.write1ByteTxRx(port, 1, A[Reg.TORQUE_ENABLE], 0) == (COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 1, A[Reg.RETURN_DELAY_TIME], 5) == (COMM_SUCCESS, 0)


def test_goal_outside_position_limits_is_a_data_limit_error(sdk):
    chain, port, ph = sdk
    assert ph.write4ByteTxRx(port, 1, A[Reg.MAX_POSITION_LIMIT], 3000)[1] == 0
    assert ph.write1ByteTxRx(port, 1, A[Reg.TORQUE_ENABLE], 1)[1] == 0
    assert ph.write4ByteTxRx(port, 1, A[Reg.GOAL_POSITION], 3001) == (COMM_SUCCESS, StatusError.DATA_LIMIT)
    assert chain.servos[1].get(Reg.GOAL_POSITION) != 3001  # nothing written
    assert ph.write1ByteTxRx(port, 1, A[Reg.OPERATING_MODE], 2)[1] == StatusError.ACCESS  # EEPROM, torque on
    assert ph.write1ByteTxRx(port, 1, A[Reg.LED], 7)[1] == StatusError.DATA_RANGE
    assert ph.write1ByteTxRx(port, 1, A[Reg.HARDWARE_ERROR_STATUS], 0)[1] == StatusError.ACCESS  # read-only


def test_motion_follows_profile_velocity(sdk):
    chain, port, ph = sdk
    ph.write4ByteTxRx(port, 1, A[Reg.PROFILE_VELOCITY], 100)  # 22.9 rev/min = 1563 tick/s
    ph.write1ByteTxRx(port, 1, A[Reg.TORQUE_ENABLE], 1)
    t0 = time.perf_counter()  # before the write: the servo starts moving when it reads the goal
    ph.write4ByteTxRx(port, 1, A[Reg.GOAL_POSITION], 2048 + 400)
    time.sleep(0.1)
    pos, _, _ = ph.read4ByteTxRx(port, 1, A[Reg.PRESENT_POSITION])
    dt = time.perf_counter() - t0
    assert 2048 < pos < 2048 + 400
    assert pos - 2048 <= 1563 * dt + 2
    assert ph.read1ByteTxRx(port, 1, A[Reg.MOVING])[0] == 1
    time.sleep(0.3)
    assert ph.read4ByteTxRx(port, 1, A[Reg.PRESENT_POSITION])[0] == 2448
    assert ph.read1ByteTxRx(port, 1, A[Reg.MOVING])[0] == 0


def test_reg_write_waits_for_action(sdk):
    chain, port, ph = sdk
    assert ph.regWriteTxRx(port, 2, A[Reg.LED], 1, [1]) == (COMM_SUCCESS, 0)
    assert chain.servos[2].get(Reg.LED) == 0 and chain.servos[2].get(Reg.REGISTERED_INSTRUCTION) == 1
    ph.action(port, 0xFE)
    time.sleep(0.02)
    assert chain.servos[2].get(Reg.LED) == 1 and chain.servos[2].get(Reg.REGISTERED_INSTRUCTION) == 0


def test_sync_write_and_sync_read(sdk):
    chain, port, ph = sdk
    sw = GroupSyncWrite(port, ph, A[Reg.LED], 1)
    for i in (1, 2, 3):
        sw.addParam(i, [1 if i != 2 else 0])
    assert sw.txPacket() == COMM_SUCCESS
    sr = GroupSyncRead(port, ph, A[Reg.LED], 1)
    for i in (1, 2, 3):
        sr.addParam(i)
    assert sr.txRxPacket() == COMM_SUCCESS
    assert [sr.getData(i, A[Reg.LED], 1) for i in (1, 2, 3)] == [1, 0, 1]


def test_bulk_write_and_bulk_read(sdk):
    chain, port, ph = sdk
    bw = GroupBulkWrite(port, ph)
    bw.addParam(1, A[Reg.LED], 1, [1])
    bw.addParam(3, A[Reg.PROFILE_VELOCITY], 4, list((77).to_bytes(4, "little")))
    assert bw.txPacket() == COMM_SUCCESS
    br = GroupBulkRead(port, ph)
    br.addParam(1, A[Reg.LED], 1)
    br.addParam(3, A[Reg.PROFILE_VELOCITY], 4)
    assert br.txRxPacket() == COMM_SUCCESS
    assert br.getData(1, A[Reg.LED], 1) == 1
    assert br.getData(3, A[Reg.PROFILE_VELOCITY], 4) == 77


def test_shutdown_drops_torque_until_reboot(sdk):
    chain, port, ph = sdk
    ph.write1ByteTxRx(port, 3, A[Reg.TORQUE_ENABLE], 1)
    chain.inject(3, HardwareError.OVERLOAD, time.perf_counter())
    value, result, error = ph.read1ByteTxRx(port, 3, A[Reg.TORQUE_ENABLE])
    assert (value, result) == (0, COMM_SUCCESS) and error & ALERT_BIT
    assert ph.read1ByteTxRx(port, 3, A[Reg.HARDWARE_ERROR_STATUS])[0] == HardwareError.OVERLOAD
    assert ph.write1ByteTxRx(port, 3, A[Reg.TORQUE_ENABLE], 1)[1] == ALERT_BIT | StatusError.RESULT_FAIL
    assert ph.reboot(port, 3) == (COMM_SUCCESS, ALERT_BIT)  # answered before restarting
    assert ph.read1ByteTxRx(port, 3, A[Reg.HARDWARE_ERROR_STATUS]) == (0, COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 3, A[Reg.TORQUE_ENABLE], 1) == (COMM_SUCCESS, 0)


def test_overheating_sets_temperature_and_error(sdk):
    chain, port, ph = sdk
    chain.inject(2, HardwareError.OVERHEATING, time.perf_counter())
    temp = ph.read1ByteTxRx(port, 2, A[Reg.PRESENT_TEMPERATURE])[0]
    assert temp > ph.read1ByteTxRx(port, 2, A[Reg.TEMPERATURE_LIMIT])[0]
    assert ph.read1ByteTxRx(port, 2, A[Reg.HARDWARE_ERROR_STATUS])[0] & HardwareError.OVERHEATING


def test_bus_watchdog_stops_and_refuses_goals(sdk):
    chain, port, ph = sdk
    ph.write1ByteTxRx(port, 1, A[Reg.BUS_WATCHDOG], 2)  # 40 ms
    ph.write1ByteTxRx(port, 1, A[Reg.TORQUE_ENABLE], 1)
    time.sleep(0.08)
    value, _, _ = ph.read1ByteTxRx(port, 1, A[Reg.BUS_WATCHDOG])
    assert value == 0xFF  # -1
    assert ph.write4ByteTxRx(port, 1, A[Reg.GOAL_POSITION], 2100)[1] == StatusError.DATA_RANGE
    assert ph.write1ByteTxRx(port, 1, A[Reg.BUS_WATCHDOG], 0)[1] == 0
    assert ph.write4ByteTxRx(port, 1, A[Reg.GOAL_POSITION], 2100)[1] == 0


def test_status_return_level_zero_answers_ping_only(sdk):
    chain, port, ph = sdk
    ph.write1ByteTxRx(port, 2, A[Reg.STATUS_RETURN_LEVEL], 0)
    assert ph.ping(port, 2)[1] == COMM_SUCCESS
    assert ph.read1ByteTxRx(port, 2, A[Reg.LED])[1] == COMM_RX_TIMEOUT


def test_fault_drop_corrupt_delay_offline(sdk):
    chain, port, ph = sdk
    chain.faults.drop(1)
    assert ph.ping(port, 1)[1] == COMM_RX_TIMEOUT
    assert ph.ping(port, 1)[1] == COMM_SUCCESS  # count=1: only one reply lost
    chain.faults.corrupt(2)
    assert ph.ping(port, 2)[1] == COMM_RX_CORRUPT
    chain.faults.delay(3, 0.01)
    t0 = time.perf_counter()
    assert ph.ping(port, 3)[1] == COMM_SUCCESS  # under the SDK's 34 ms timeout: just late
    assert time.perf_counter() - t0 >= 0.01
    chain.faults.add(Fault.parse("offline:2"))
    assert ph.ping(port, 2)[1] == COMM_RX_TIMEOUT
    chain.faults.set_offline(2, False)
    assert ph.ping(port, 2)[1] == COMM_SUCCESS


def test_fault_text_form():
    assert Fault.parse("delay:3:0.05:2") == Fault(Fault.parse("delay:3:0.05").kind, 3, 2, 0.05)
    with pytest.raises(SimError, match="unknown kind 'melt'"):
        Fault.parse("melt:3")
    with pytest.raises(SimError, match="expected drop:ID"):
        Fault.parse("drop:x")


def test_wire_timing_at_the_baud_rate():
    ids = list(range(1, 21))
    for baud, lo in ((1_000_000, 3.3e-3), (2_000_000, 1.65e-3)):
        chain = VirtualChain(ids, return_delay=0)
        with VirtualBus(chain, baud=baud) as link:
            port = PortHandler(link.path)
            port.openPort()
            port.setBaudRate(baud)
            ph = PacketHandler(2.0)
            sr = GroupSyncRead(port, ph, A[Reg.PRESENT_POSITION], 4)
            for i in ids:
                sr.addParam(i)
            best = min(_timed(sr.txRxPacket) for _ in range(5))
            port.closePort()
        assert best >= lo  # 34 + 20 x 15 bytes x 10 bits / baud


def _timed(fn):
    t0 = time.perf_counter()
    assert fn() == COMM_SUCCESS
    return time.perf_counter() - t0


def test_the_remote_chain_brings_back_values_and_errors(sdk, chain_process):
    chain, port, ph = sdk
    assert chain.servos[3].get(Reg.ID) == 3
    with pytest.raises(SimError, match="no virtual servo 99"):
        chain.inject(99, HardwareError.OVERLOAD, time.perf_counter())
    with pytest.raises(SimError, match="through a call"):
        chain.fast_sync_read = False
    fresh = chain_process.new_chain([7], return_delay=0)  # the old chain and its pty are gone
    assert fresh.path and fresh.servos[7].get(Reg.ID) == 7
