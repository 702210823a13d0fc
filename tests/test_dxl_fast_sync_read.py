"""FAST_SYNC_READ (0x8A): the virtual chain answers it as the XM430 firmware does (one
status packet from BROADCAST_ID), the real SDK's fastSyncRead reads it, and the driver
uses it where the servos answer it, SYNC_READ where not and for every retry."""

import numpy as np
import pytest
from dynamixel_sdk import (
    COMM_RX_CORRUPT,
    COMM_RX_TIMEOUT,
    COMM_SUCCESS,
    GroupSyncRead,
    PacketHandler,
    PortHandler,
)

from controller.virtual_robot import virtual_robot
from dynamixel.control_table import Reg, load_control_table
from dynamixel.packet import crc16, fast_status_length, split_fast_status
from dynamixel.protocol import BROADCAST_ID, HEADER, Instruction
from dynamixel.servo_table import demo_table
from sim.dxl import VirtualBus, VirtualChain

T = load_control_table()
POS = T[Reg.PRESENT_POSITION]


@pytest.fixture
def sdk():
    chain = VirtualChain([1, 2, 3], positions={1: 100, 2: 2048, 3: 4000}, return_delay=0)
    with VirtualBus(chain) as link:
        port = PortHandler(link.path)
        assert port.openPort() and port.setBaudRate(2_000_000)
        yield chain, port, PacketHandler(2.0)
        port.closePort()


def test_one_status_packet_from_broadcast_with_a_block_per_servo(sdk):
    chain, port, ph = sdk
    ids = [3, 1, 2]
    assert ph.syncReadTx(port, POS.address, POS.size, ids, len(ids), True) == COMM_SUCCESS
    rx, result = ph.rxPacket(port, True)
    raw = bytes(rx)
    assert result == COMM_SUCCESS
    assert raw[:4] == HEADER and raw[4] == BROADCAST_ID and raw[7] == Instruction.STATUS
    assert raw[5] | raw[6] << 8 == fast_status_length(3, POS.size) == 1 + 3 * (4 + 4)
    # each block's CRC is the CRC of the packet up to it; the last one is the packet's
    for k in range(3):
        end = 8 + (k + 1) * (POS.size + 4)
        assert raw[end - 2] | raw[end - 1] << 8 == crc16(raw[: end - 2])
    assert len(raw) == end
    # what the bench's wire bound counts for the status is what the chain sends
    from controller.bus.wire import cycle_bytes
    assert cycle_bytes(3, 4, POS.size, "fast")["status_packets"] == len(raw)
    assert cycle_bytes(20, 4, 10, "fast")["status_packets"] == 288
    got = split_fast_status(raw, ids, POS.size)
    assert {i: (e, POS.decode(d)) for i, (e, d) in got.items()} == {3: (0, 4000), 1: (0, 100), 2: (0, 2048)}
    assert split_fast_status(raw, [1, 2, 3], POS.size) is None  # not in the order asked
    assert chain.counts[Instruction.FAST_SYNC_READ] == 1


def test_the_sdks_fast_sync_read_reads_every_servo(sdk):
    chain, port, ph = sdk
    sr = GroupSyncRead(port, ph, POS.address, POS.size)
    for i in (1, 2, 3):
        sr.addParam(i)
    assert sr.fastSyncRead() == COMM_SUCCESS
    assert [sr.getData(i, POS.address, POS.size) for i in (1, 2, 3)] == [100, 2048, 4000]


def test_a_silent_servo_cuts_the_packet_short_and_old_firmware_sends_nothing(sdk):
    chain, port, ph = sdk
    chain.faults.set_offline(2)
    sr = GroupSyncRead(port, ph, POS.address, POS.size)
    for i in (1, 2, 3):
        sr.addParam(i)
    assert sr.fastSyncRead() == COMM_RX_CORRUPT  # servo 1's block, then nothing
    chain.faults.set_offline(2, False)
    chain.fast_sync_read = False
    assert sr.fastSyncRead() == COMM_RX_TIMEOUT


def cycle_a_while(bus, n=20):
    bus.check_models()
    bus.configure()
    bus.torque_on()
    for k in range(n):
        state = bus.cycle(0.1 * np.sin(np.linspace(0, 1, len(bus.ids)) + 0.1 * k))
    return state


def test_the_driver_reads_with_fast_sync_read_where_the_servos_answer_it():
    """Counts, not timing: on a loaded machine a cycle may fail within the error budget
    (and then retry with SYNC_READ); the first try of every cycle is the fast read."""
    table = demo_table(range(1, 7))
    with virtual_robot(table, max_step=0.2) as (chain, link, bus):
        cycle_a_while(bus)
        assert bus.fast_read is True
        assert chain.counts[Instruction.FAST_SYNC_READ] >= 20
        assert chain.counts[Instruction.SYNC_READ] <= bus.stats["retries"] + bus.stats["failed_cycles"] * bus.retries + 1
        want = [s.get(Reg.PRESENT_POSITION) for _, s in sorted(chain.servos.items())]
        np.testing.assert_allclose(bus.read_state().position, bus.conv.to_radians(want), atol=0.01)


def test_the_driver_falls_back_to_sync_read_and_says_so():
    table, said = demo_table(range(1, 5)), []
    chain = VirtualChain(table.ids, fast_sync_read=False)
    with virtual_robot(table, chain=chain, max_step=0.2, log=said.append) as (chain, link, bus):
        cycle_a_while(bus)
        assert bus.fast_read is False
        assert any("do not answer FAST_SYNC_READ" in m for m in said)
        assert chain.counts[Instruction.FAST_SYNC_READ] == 1  # asked once, in configure()
        assert chain.counts[Instruction.SYNC_READ] >= 20  # every cycle read with SYNC_READ


def test_a_servo_lost_mid_run_is_named_by_the_sync_read_retry():
    from controller.bus.errors import SafeStopError

    table = demo_table(range(1, 5))
    with virtual_robot(table, max_step=0.2, error_budget_s=0.05) as (chain, link, bus):
        cycle_a_while(bus, 5)
        chain.faults.set_offline(3)
        with pytest.raises(SafeStopError, match=r"servo 3 \(j3\)"):
            for _ in range(100):
                bus.cycle(np.zeros(4))
        assert chain.counts[Instruction.SYNC_READ] > 0
