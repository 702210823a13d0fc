"""Every fault type through the driver: documented behaviour, and never a goal
outside the joint limits."""

import time

import numpy as np
import pytest

from controller.bus import HardwareFaultError, SafeStopError
from controller.virtual_robot import virtual_robot
from dynamixel.protocol import HardwareError
from dynamixel.servo_table import demo_table

GOAL = np.array([0.4, -0.4, 0.2, 2.0])  # the last is beyond the +-1.5 rad limit


@pytest.fixture
def live():
    table = demo_table(range(1, 5))
    logs = []
    with virtual_robot(table, error_budget_s=0.2, log=logs.append) as (chain, link, bus):
        bus.configure()
        bus.torque_on()
        yield chain, link, bus, logs
        assert_goals_within_limits(chain, bus)


def assert_goals_within_limits(chain, bus):
    for k, i in enumerate(bus.ids):
        seen = list(chain.servos[i].goal_writes)
        assert all(bus.conv.tick_min[k] <= g <= bus.conv.tick_max[k] for g in seen), (i, min(seen), max(seen))


def torque(chain):
    return [s.torque_on for _, s in sorted(chain.servos.items())]


@pytest.mark.parametrize("fault", ["drop", "corrupt"])
def test_a_lost_or_corrupt_reply_is_retried(live, fault):
    chain, link, bus, logs = live
    getattr(chain.faults, fault)(3)
    state = bus.cycle(GOAL)
    assert state.fresh and bus.stats["retries"] >= 1 and bus.stats["failed_cycles"] == 0
    assert (3, fault) in [(i, k.value) for i, k in chain.faults.log]


def test_a_short_delay_is_only_latency(live):
    chain, link, bus, logs = live
    chain.faults.delay(2, 0.002)
    t0 = time.perf_counter()
    assert bus.cycle(GOAL).fresh
    assert time.perf_counter() - t0 >= 0.002


def test_a_delay_past_the_timeout_is_retried(live):
    chain, link, bus, logs = live
    chain.faults.delay(2, 0.020)  # > 2 x 5 ms latency + 2 ms: the first try times out
    assert bus.cycle(GOAL).fresh
    assert bus.stats["retries"] >= 1


def test_a_delay_past_every_retry_is_a_stale_cycle_then_recovers(live):
    chain, link, bus, logs = live
    bus.cycle(GOAL)
    chain.faults.delay(2, 0.1)  # longer than three timeouts
    assert not bus.cycle(GOAL).fresh
    assert "servo 2 (j2)" in logs[-1]
    time.sleep(0.1)
    assert bus.cycle(GOAL).fresh


def test_an_offline_servo_is_tolerated_within_the_budget_then_stops_the_robot(live):
    chain, link, bus, logs = live
    bus.cycle(GOAL)
    chain.faults.set_offline(4)
    state = bus.cycle(GOAL)
    assert not state.fresh  # last good values, flagged stale
    assert "servo 4 (j4)" in logs[-1] and "present_current..present_position" in logs[-1]
    with pytest.raises(SafeStopError, match=r"longer than the 0.200 s error budget.*servo 4 \(j4\).*3 tries"):
        for _ in range(100):
            bus.cycle(GOAL)
    assert torque(chain)[:3] == [False, False, False]
    # the unreachable servo keeps torque on, but its own bus watchdog stops it
    time.sleep(0.12)
    chain.update(time.perf_counter())
    assert chain.servos[4].watchdog_expired
    with pytest.raises(SafeStopError, match="is stopped"):
        bus.cycle(GOAL)
    chain.faults.set_offline(4, False)  # reconnected: resume, torque on, carry on
    bus.resume()
    bus.torque_on()
    assert bus.cycle(GOAL).fresh and all(torque(chain))


@pytest.mark.parametrize(("bits", "text"), [(HardwareError.OVERLOAD, "overload"),
                                             (HardwareError.OVERHEATING, "overheating")])
def test_hardware_error_stops_the_robot_and_reboot_recovers(live, bits, text):
    chain, link, bus, logs = live
    bus.cycle(GOAL)
    chain.inject(2, bits, time.perf_counter())
    with pytest.raises(HardwareFaultError, match=rf"servo 2 \(j2\): {text}"):
        bus.cycle(GOAL)
    assert torque(chain) == [False] * 4
    assert bus.reboot_faulted() == [2]
    bus.torque_on()
    assert bus.cycle(GOAL).fresh and torque(chain) == [True] * 4


def test_unplugging_mid_run_ends_in_a_clean_stop(live):
    chain, link, bus, logs = live
    for _ in range(3):
        bus.cycle(GOAL)
    link.unplug()
    with pytest.raises(SafeStopError, match=r"serial port .* lost mid-run; robot stopped"):
        for _ in range(10):
            bus.cycle(GOAL)
    assert "safe stop (serial port" in logs[-1] and "watchdog" in logs[-1]
    bus.close()  # no hang, no second error


def test_paused_host_rearms_the_watchdog(live):
    chain, link, bus, logs = live
    bus.cycle(GOAL)
    time.sleep(0.15)  # > 100 ms watchdog: the servos stopped and refuse goals
    assert any(s.watchdog_expired for s in chain.servos.values())
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        state = bus.cycle(GOAL)
        if np.allclose(state.position[:3], GOAL[:3], atol=0.01):
            break
    assert not any(s.watchdog_expired for s in chain.servos.values())
    assert np.allclose(state.position[:3], GOAL[:3], atol=0.01)


def test_goals_written_without_reads_feed_the_watchdog_and_nothing_else(live):
    """write_goals() alone for three watchdog periods: one packet per goal (no clearing
    and re-arming of the watchdog before each, as if the servos had not heard from the
    driver since torque on), and no servo stopped."""
    from dynamixel.protocol import Instruction

    chain, link, bus, logs = live
    before = chain.counts[Instruction.SYNC_WRITE]
    n, t_end = 0, time.monotonic() + 0.3
    while time.monotonic() < t_end:
        bus.write_goals(GOAL)
        n += 1
        time.sleep(0.005)
    assert chain.counts[Instruction.SYNC_WRITE] - before == n
    with chain.lock:
        chain.update(time.perf_counter())
        assert not any(s.watchdog_expired for s in chain.servos.values())


def test_a_servo_cut_off_past_its_watchdog_is_held_where_it_stood_and_rearmed():
    """Servo 2 hears nothing for 0.25 s while the host cycles on (a loose connector; a
    starved process whose clock never paused): its watchdog stops it and it refuses goals,
    with no reply to say so. The driver's read of Bus Watchdog finds it, holds it where it
    stands and re-arms it: it follows again, its goal never jumping by more than one
    cycle's cap toward the goals it missed."""
    from dynamixel.control_table import Reg

    table = demo_table(range(1, 5))
    logs = []
    with virtual_robot(table, error_budget_s=2.0, log=logs.append) as (chain, link, bus):
        bus.configure()
        bus.torque_on()
        bus.cycle(np.zeros(4))
        chain.faults.set_offline(2)
        t_end = time.monotonic() + 0.25
        while time.monotonic() < t_end:
            bus.cycle(GOAL)
        chain.faults.set_offline(2, False)
        with chain.lock:
            chain.update(time.perf_counter())
            assert chain.servos[2].watchdog_expired
        goals, state = [], None
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            with chain.lock:
                goals.append(chain.servos[2].get(Reg.GOAL_POSITION))
            state = bus.cycle(GOAL)
            if np.allclose(state.position[:3], GOAL[:3], atol=0.01):
                break
        assert np.allclose(state.position[:3], GOAL[:3], atol=0.01)
        assert bus.stats["watchdog_trips"] == 1
        assert any("bus watchdog had stopped servo 2 (j2)" in m and "re-armed" in m for m in logs)
        k = bus.ids.index(2)
        q = np.array([bus.conv.to_radians(np.full(4, g))[k] for g in goals])
        assert np.abs(np.diff(q)).max() <= bus.limiter.max_step + 1e-3
    assert not chain.servos[2].watchdog_expired


def test_torque_on_behind_a_slow_adapter_trips_no_watchdog(monkeypatch):
    """Torque on is a round trip per servo: behind a USB adapter's 16 ms latency timer, 20
    servos take 0.3 s, three times the watchdog. No servo has stopped itself by the first
    cycle, and every one is armed."""
    from dynamixel.control_table import Reg

    table = demo_table(range(1, 21))
    with virtual_robot(table) as (chain, link, bus):
        bus.configure()
        write = bus.write_register

        def slow_write(dxl_id, name, value):
            write(dxl_id, name, value)
            if name is Reg.TORQUE_ENABLE:
                time.sleep(0.016)

        monkeypatch.setattr(bus, "write_register", slow_write)
        bus.torque_on()
        bus.cycle(np.zeros(20))
        with chain.lock:
            chain.update(time.perf_counter())
            assert [i for i, s in sorted(chain.servos.items()) if s.watchdog_expired] == []
            assert [s.get(Reg.BUS_WATCHDOG) for _, s in sorted(chain.servos.items())] == [5] * 20


@pytest.mark.parametrize("patience, starts", [(0.0, False), (1.0, True)])
def test_start_up_waits_out_a_host_too_busy_to_read_replies_in_time(patience, starts):
    """Replies lost for longer than `retries` tries during start-up (a starved host reads
    them after their timeout): the servo check, configuration and torque on retry for the
    set-up patience instead of failing the start; a servo really missing is still named."""
    from controller.bus import BusConfigError

    table = demo_table(range(1, 5))
    with virtual_robot(table, setup_patience_s=patience) as (chain, link, bus):
        chain.faults.drop(2, 6)  # twice the three tries
        chain.faults.drop(3, 5)
        if not starts:
            with pytest.raises(BusConfigError, match=r"not answering: servo 2 \(j2\), servo 3 \(j3\)$"):
                bus.check_models()
            return
        bus.check_models()
        bus.configure()
        chain.faults.drop(4, 5)
        bus.torque_on()
        assert torque(chain) == [True] * 4
        chain.faults.drop(3, 5)
        bus.torque_off()  # each servo's confirmation as patient
        assert torque(chain) == [False] * 4
        chain.faults.set_offline(1)
        t = time.monotonic()
        with pytest.raises(BusConfigError, match="not answering"):
            bus.check_models()
        assert 1.0 <= time.monotonic() - t < 3.0  # the patience, then the missing servo named
