"""Real-time scheduling: the loop's threads and the model worker under SCHED_FIFO when the
process may, a clear fallback when it may not, and the normal scheduler back afterwards."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

from controller import realtime  # noqa: E402

CLIP = "controller/data/demo_actor.h5"
KEY = "S001C001P005R019A058"
may_rt = pytest.mark.skipif(os.geteuid() != 0, reason="SCHED_FIFO needs root here")


def _in_child(code: str) -> str:
    """Run `code` in a fresh interpreter (scheduling changes stay out of the test process)."""
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_priority_out_of_range_is_refused_naming_the_range():
    with pytest.raises(ValueError, match=r"priority 100 is outside 0\.\.99"):
        realtime.enter(100)
    with pytest.raises(ValueError, match="outside"):
        realtime.enter(-1)


def test_priority_zero_changes_nothing():
    before = os.sched_getscheduler(0)
    assert realtime.enter(0) == {"policy": "normal", "priority": 0}
    assert os.sched_getscheduler(0) == before


@may_rt
def test_enter_sets_fifo_and_leave_restores_the_normal_scheduler():
    out = _in_child("""
        import os
        from controller import realtime
        with realtime.realtime(20) as state:
            inside = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
        print(state["policy"], inside[0] == os.SCHED_FIFO, inside[1], os.sched_getscheduler(0) == os.SCHED_OTHER)
    """)
    assert out == "fifo True 20 True"


@may_rt
def test_without_the_privilege_the_reason_is_reported_and_nothing_changes():
    out = _in_child("""
        import os
        from controller import realtime
        os.setresuid(65534, 65534, 65534)  # nobody: no CAP_SYS_NICE, no rtprio limit
        state = realtime.enter(30)
        print(state["policy"], state["requested"], os.sched_getscheduler(0) == os.SCHED_OTHER)
        print(state["error"])
    """)
    first, why = out.splitlines()
    assert first == "normal 30 True"
    assert "SCHED_FIFO needs root, CAP_SYS_NICE or an rtprio limit" in why


@may_rt
def test_a_session_runs_its_loop_and_worker_under_fifo_and_gives_it_back():
    from controller import session_options as so
    from controller.session import run_session

    before = os.sched_getscheduler(0)
    rep, _ = run_session(so.SessionOptions(so.SourceOptions(CLIP, keys=[KEY]), robot="op3",
                                        sinks=so.SinkOptions(sim_mode="pinned"),
                                        run=so.RunOptions(virtual_time=True, max_seconds=2.0, rt_priority=30)))
    assert rep["realtime"] == {"policy": "fifo", "priority": 30}
    assert rep["model_stage"]["realtime"] == {"policy": "fifo", "priority": 29}
    assert rep["stopped_by"] == "time limit" and rep["commands"] > 0
    assert os.sched_getscheduler(0) == before  # the test process is back to normal


@pytest.mark.parametrize("command,default", [(["run", "--source", "x"], 50), (["bench", "loop"], 50),
                                             (["demo"], 0)])
def test_the_commands_take_a_priority_and_document_it(command, default, capsys):
    from controller.cli import build_parser

    p = build_parser()
    assert p.parse_args(command).rt_priority == default
    assert p.parse_args(command + ["--rt-priority", "0"]).rt_priority == 0
    with pytest.raises(SystemExit):
        p.parse_args(command + ["--help"])
    assert "SCHED_FIFO" in capsys.readouterr().out


def test_a_bad_priority_on_the_command_line_names_the_range(capsys):
    from controller.cli import build_parser

    with pytest.raises(SystemExit):
        build_parser().parse_args(["run", "--source", "x", "--rt-priority", "120"])
    assert "'120' is not a priority 0..99 (0 = off)" in capsys.readouterr().err
