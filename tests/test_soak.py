"""The soak's accounting: a session that fails to start is counted and explained, and a
soak whose sessions mostly never started does not pass whatever its totals."""

import pytest

from controller.soak import summarize

ZERO = {"crashes": 0, "silent_thread_deaths": 0, "goals_outside_limits": 0, "wire_breaches": 0,
        "lost_recording_frames": 0, "torque_left_on": 0}


def counts(commands):
    return {"frames_sent": 0, "hostile_datagrams": 0, "frames_in": 0, "commands": commands, "rejected": 0,
            "bus_cycles": 0, "bus_failed_cycles": 0, "goal_writes": 0}


def ran(k, start_s=12.0, load=3.0):
    return {"session": k, "ending": "time limit", "start_s": start_s, "load_1min": load, "commands": 900}


def failed(k):
    return {"session": k, "ending": "worker kill", "start_s": 40.0, "load_1min": 19.0,
            "start_failure": "BusConfigError: servo check failed on /dev/pts/3: not answering: servo 4 (j4)"}


def test_sessions_that_did_not_start_are_counted_with_their_reason():
    r = summarize([ran(0, 10.0), failed(1), ran(2, 30.0, 5.0)], counts(1800), dict(ZERO))
    assert (r["sessions"], r["sessions_started"], r["sessions_not_started"]) == (3, 2, 1)
    assert r["commands_per_started_session"] == 900.0 and r["commands"] == 1800
    assert r["start_failures"] == [failed(1)["start_failure"]]
    assert r["start_s_median_max"] == [30.0, 30.0] and r["load_1min_min_median_max"] == [3.0, 5.0, 19.0]
    assert r["all_zero"] and r["passed"]


@pytest.mark.parametrize("sessions, totals, passed", [
    ([failed(0), failed(1), ran(2)], ZERO, False),  # all zero, but most never ran
    ([], ZERO, False),
    ([ran(0), ran(1)], {**ZERO, "wire_breaches": 1}, False),
    ([ran(0), failed(1)], ZERO, True),
])
def test_a_soak_passes_only_when_its_sessions_ran(sessions, totals, passed):
    assert summarize(sessions, counts(0), dict(totals))["passed"] is passed
