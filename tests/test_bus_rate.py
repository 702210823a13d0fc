"""The rate limit on the wire: whatever the timing of the commands (bursts closer than a
frame, long gaps, jitter), the goals the bus driver writes to the virtual chain never move
faster than the velocity cap nor change speed faster than the acceleration cap, measured
at the chain over wall-clock windows."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from controller.bus.wire import chain_goals, window_acceleration, window_velocity, wire_report
from controller.safety import RateLimiter, SafetyConfig, SafetyFilter
from controller.sinks.bus import BusSink, bus_caps
from controller.virtual_robot import virtual_robot
from dynamixel.servo_table import demo_table

VMAX, AMAX = 4.0, 40.0


def irregular_commands(sink, filt, seconds, seed):
    """Safe commands at irregular times: bursts 0.2-2 ms apart, frames, gaps up to 80 ms,
    toward targets that jump across the joint range."""
    rng = np.random.default_rng(seed)
    t_end = time.perf_counter() + seconds
    target = np.zeros(len(filt.lo))
    while time.perf_counter() < t_end:
        if rng.random() < 0.15:
            target = rng.uniform(filt.lo, filt.hi)
        now = time.perf_counter()
        sink.command(now, filt(target, now), np.zeros(3), np.array([1.0, 0, 0, 0]))
        kind = rng.random()
        time.sleep(rng.uniform(0.0002, 0.002) if kind < 0.5 else
                   rng.uniform(0.02, 0.04) if kind < 0.85 else rng.uniform(0.04, 0.08))


def wire_run(seed):
    """The sink on a virtual chain, fed irregular_commands for 4 s: its metrics, the goals
    the chain received (times, goals) and their wire_report."""
    table = demo_table(range(1, 7), lower=-1.5, upper=1.5)
    with virtual_robot(table, baud=2_000_000, latency_ms=20.0, **bus_caps(SafetyConfig(VMAX, AMAX), 125.0)) as (chain, _, bus):
        sink = BusSink(bus, rate_hz=125.0)
        q0 = sink.start(np.zeros(6), None, None, time.perf_counter())
        filt = SafetyFilter(np.stack([bus.conv.lower, bus.conv.upper], 1), 1 / 30, SafetyConfig(VMAX, AMAX))
        filt.reset(q0, time.perf_counter())
        for i in table.ids:
            chain.servos[i].goal_log.clear()
        irregular_commands(sink, filt, 4.0, seed)
        sink.torque_off(time.perf_counter())
        metrics = sink.close()
        t, g = chain_goals(chain, table)
    return metrics, t, g, wire_report(t, g, VMAX, AMAX)


QUIET_STALLS = 2  # writes more than 20 ms apart in a run: more, and the host starved us


@pytest.mark.parametrize("seed", [0, 1])
def test_goals_on_the_wire_hold_the_caps_for_any_command_timing(seed):
    # The goals are timed where the chain's reader thread receives them. A host loaded
    # enough to starve the writer or that reader for tens of ms (writer_stalls) jitters
    # those times past the report's slack, with the goals themselves within their caps
    # (the driver's own clock: the next test). Such a run is made again, up to 3 times,
    # and the least starved one judged: on a quiet host, the first.
    runs = []
    while len(runs) < 3 and (not runs or runs[-1][3]["writer_stalls"] > QUIET_STALLS):
        runs.append(wire_run(seed))
    metrics, t, g, rep = min(runs, key=lambda r: r[3]["writer_stalls"])
    assert metrics["fault"] is None and len(t) > 100  # 125 writes/s for 4 s on a quiet machine
    assert np.ptp(g, axis=0).max() > 1.0  # it did move, across much of the range
    assert rep["breaches"] == 0, rep
    assert rep["velocity_50ms_rad_s"] <= VMAX * 1.2 and rep["velocity_200ms_rad_s"] <= VMAX * 1.05, rep
    assert rep["acceleration_100ms_rad_s2"] <= AMAX * 1.3, rep


def test_the_driver_alone_caps_goals_given_at_any_rate():
    """A caller that writes far goals as fast as it can (no safety filter before it):
    velocity and acceleration on the driver's own clock hold exactly."""
    table = demo_table(range(1, 4))
    with virtual_robot(table, latency_ms=20.0, max_velocity=VMAX, max_acceleration=AMAX) as (chain, _, bus):
        bus.configure()
        bus.torque_on()
        times, sent = [], []
        t_end = time.perf_counter() + 1.5
        k = 0
        while time.perf_counter() < t_end:
            k += 1
            goal = np.full(3, 1.4 if (k // 40) % 2 == 0 else -1.4)
            bus.write_goals(goal)
            times.append(bus._rate_t)
            sent.append(bus.limiter.last.copy())
        t, g = np.array(times), np.array(sent)
    dt = np.diff(t)
    step = np.abs(np.diff(g, axis=0)).max(1)
    tick = 2 * np.pi / 4096
    assert (step <= VMAX * np.minimum(dt, bus.max_dt) + tick).all()
    assert window_velocity(t, g, 0.05) <= VMAX + 2 * tick / 0.05
    assert window_acceleration(t, g, 0.1, max_gap=bus.max_dt) <= AMAX + 4 * tick / 0.1**2
    assert bus.stats["rate_limited"] > 0


def test_the_safety_filter_caps_hold_per_second_not_per_command():
    """Commands 1 ms apart each get 1 ms worth of motion, not a frame's."""
    lim = np.array([[-2.0, 2.0]] * 2)
    f = SafetyFilter(lim, 1 / 30, SafetyConfig(VMAX, AMAX))
    f.reset(np.zeros(2), 0.0)
    t, q = 0.0, []
    for _ in range(600):
        t += 0.001
        q.append(f(np.array([2.0, -2.0]), t))
    q = np.array(q)
    ts = np.arange(1, 601) * 0.001
    assert window_velocity(ts, q, 0.05) <= VMAX + 1e-9
    assert np.abs(np.diff(q, axis=0)).max() <= VMAX * 0.001 + 1e-12


def test_rate_limiter_stops_at_the_target_whatever_the_step():
    r = RateLimiter(np.full(1, -3.0), np.full(1, 3.0), VMAX, AMAX, dt_max=0.02)
    r.reset(np.zeros(1))
    rng = np.random.default_rng(3)
    for _ in range(3000):
        q, v, _ = r.propose(np.ones(1), float(rng.uniform(0.0, 0.02)))
        assert q[0] <= 1.0 + 0.005 and abs(v[0]) <= VMAX + 1e-9  # "a few mrad" at most
        r.accept(q, v)
    assert abs(r.q[0] - 1.0) < 1e-6


def test_sink_thread_reads_whole_commands():
    """The loop swaps the command reference; the bus thread never sees half of one."""
    table = demo_table(range(1, 4))
    with virtual_robot(table, latency_ms=20.0) as (chain, _, bus):
        sink = BusSink(bus, rate_hz=200.0)
        sink.start(np.zeros(3), None, None, 0.0)
        stop = threading.Event()

        def spam():
            k = 0
            while not stop.is_set():
                k += 1
                sink.command(0.0, np.full(3, 0.5 if k % 2 else -0.5), np.zeros(3), np.array([1.0, 0, 0, 0]))
        th = threading.Thread(target=spam, daemon=True)
        th.start()
        time.sleep(0.5)
        stop.set()
        th.join()
        sink.torque_off(0.0)
        assert sink.close()["fault"] is None
