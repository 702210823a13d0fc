"""Property: whatever goal stream arrives (jumps, out-of-range values, NaN), every
goal that reaches a servo is inside its limits and within the per-cycle step cap."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from controller.bus import BusConfigError
from controller.virtual_robot import virtual_robot
from dynamixel.servo_table import demo_table

N = 3
MAX_STEP = 0.15  # [rad]
goal = st.lists(st.one_of(st.floats(-6.0, 6.0), st.just(float("nan"))), min_size=N, max_size=N)


@pytest.fixture(scope="module")
def live():
    table = demo_table(range(1, N + 1), lower=-1.2, upper=0.9)
    with virtual_robot(table, max_step=MAX_STEP) as (chain, link, bus):
        bus.configure()
        bus.torque_on()
        yield chain, bus


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(stream=st.lists(goal, min_size=1, max_size=8))
def test_random_goal_streams_stay_inside_limits_and_step_cap(live, stream):
    chain, bus = live
    tick_per_rad = 4096 / (2 * np.pi)
    for i in bus.ids:
        chain.servos[i].goal_writes.clear()
    previous = bus.limiter.last.copy()
    for q in stream:
        if any(np.isnan(q)):
            with pytest.raises(BusConfigError, match="must be finite"):
                bus.cycle(q)
            continue
        state = bus.cycle(q)
        assert state.fresh
        sent = bus.limiter.last
        assert np.all(np.abs(sent - previous) <= MAX_STEP + 1.0 / tick_per_rad)
        assert np.all(sent >= bus.conv.lower - 1.0 / tick_per_rad)
        assert np.all(sent <= bus.conv.upper + 1.0 / tick_per_rad)
        previous = sent.copy()
    for k, i in enumerate(bus.ids):
        for g in chain.servos[i].goal_writes:
            assert bus.conv.tick_min[k] <= g <= bus.conv.tick_max[k]
