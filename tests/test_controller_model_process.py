"""The model stage in a worker process: the same reactor frames as in the loop's process
(the shipped model, bit for bit), a clean stop, and every way the worker can fail (killed,
raising, hung, its loop gone) surfacing as an error instead of a hang."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from controller.model_process import ModelProcess, ModelWorkerError  # noqa: E402
from controller.sources.replay import load_actor  # noqa: E402

CLIP = "controller/data/demo_actor.h5"
KEYS = ["S001C001P005R019A058", "S001C001P005R121A050"]


@pytest.fixture(scope="module")
def actor():
    a, _ = load_actor(CLIP, KEYS)
    return a


@pytest.fixture(scope="module")
def inline_stage():
    from controller.model_stage import InProcessModel, load_model

    model, info = load_model(None, seed=0)  # the shipped marrs/weights/nano
    assert info.trained, "the shipped weights are missing"
    return lambda: InProcessModel(model, seed=0, reanchor=info.trained, untrained=not info.trained)


def chunks(n_frames: int, sizes=(1, 3, 2, 1, 5, 4, 1)):
    i, j = 0, 0
    while i < n_frames:
        n = min(sizes[j % len(sizes)], n_frames - i)
        yield i, n
        i, j = i + n, j + 1


def drive(stage, actor, n, reset_at=None):
    """Push frames 0..n in uneven bursts (a reset to a new segment at `reset_at`); every
    (actor index, reactor pose) that comes back."""
    got = []
    for i, m in chunks(n):
        if reset_at is not None and i <= reset_at < i + m:
            stage.submit(i, actor[i:reset_at])
            stage.reset(reset_at)  # answers still on their way are for the old segment
            i, m = reset_at, i + m - reset_at
        stage.submit(i, actor[i:i + m])
        got += stage.collect()
    deadline = time.perf_counter() + 30
    while stage.pending and time.perf_counter() < deadline:
        stage.wait(0.05)
    return got + stage.collect()


def test_worker_gives_exactly_the_in_process_stage_frames(actor, inline_stage):
    n, reset_at = 96, 50
    ref_stage = inline_stage()
    ref = drive(ref_stage, actor, n, reset_at)
    with ModelProcess(None, seed=0) as w:
        info = w.wait_ready()
        assert info["trained"] and info["path"].endswith("marrs/weights/nano") and w.r == 4
        got = drive(w, actor, n, reset_at)
        assert w.pending == 0
        st = w.close()
    # frames 0..47 of the first segment, then 50..93 of the second (a whole token each)
    assert [k for k, _ in got] == [k for k, _ in ref]
    assert [k for k, _ in got] == list(range(48)) + list(range(50, 94))
    for (k, a), (_, b) in zip(got, ref, strict=True):
        assert a.dtype == np.float32 and np.array_equal(a, b), f"reactor frame {k} differs"
    assert not np.allclose(got[0][1], got[40][1])  # the reaction moves
    assert st["exitcode"] == 0 and st["torch_threads"] == 1 and st["cpu_s"] > 0
    assert st["tokens"] == 23 and st["compute_ms"]["p50"] > 0


def test_a_session_records_the_same_reaction_with_the_worker_and_in_process(tmp_path):
    _same_reaction_both_ways(tmp_path, KEYS[:1])


@pytest.mark.slow
def test_every_demo_clip_gets_the_same_reaction_with_the_worker_and_in_process(tmp_path):
    from controller.data import DEMO_KEYS

    _same_reaction_both_ways(tmp_path, list(DEMO_KEYS))  # three clips streamed back to back


def _same_reaction_both_ways(tmp_path, keys):
    from controller import session_options as so
    from controller.session import run_session
    from controller.sinks.recorder import read_recording

    reps, recs = {}, {}
    for mode in (True, False):
        rec = tmp_path / f"{mode}.jsonl"
        o = so.SessionOptions(so.SourceOptions(CLIP, keys=keys), robot="op3", model=so.ModelOptions(worker=mode),
                           sinks=so.SinkOptions(sim_mode="pinned"),
                           outputs=so.OutputOptions(record=str(rec)), run=so.RunOptions(virtual_time=True))
        reps[mode], _ = run_session(o)
        recs[mode] = read_recording(rec)
    w, i = reps[True], reps[False]
    assert w["model_stage"]["process"] == "worker" and w["model_stage"]["exitcode"] == 0
    assert i["model_stage"]["process"] == "loop (in-process)"
    assert w["stopped_by"] == i["stopped_by"] == "end of stream"
    assert w["frames_in"] == i["frames_in"] == len(recs[True].actor)
    assert np.array_equal(recs[True].reactor, recs[False].reactor)  # bit for bit
    assert len(recs[True].reactor) == w["frames_in"] - w["frames_in"] % 4  # every token answered
    # the answer to actor frame k waits for frame k + 3 and for the model in both modes
    for rep in (w, i):
        assert 99.0 <= rep["latency_ms"]["p50"] < rep["latency_target_ms"]
        assert rep["latency_ms"]["n"] >= rep["frames_in"] // 2  # (a burst answers only its newest)
        assert rep["slowest_tick"]["ms"] == rep["stages_ms"]["tick"]["max"]
    # the worker's compute is not in the loop's tick: sending and taking frames is cheap
    assert w["stages_ms"]["model"]["p50"] < 0.5 * w["model_stage"]["compute_ms"]["p50"]


def test_worker_killed_mid_stream_stops_the_loop_with_an_error_and_torque_off(actor):
    from controller.clock import RealClock
    from controller.loop import ReactionLoop
    from controller.retarget_stage import RetargetStage, rest_frame
    from controller.safety import SafetyFilter
    from controller.sinks.sim import SimSink
    from controller.sources.replay import FileSource
    from controller.watchdog import Watchdog
    from retarget.robots import load_robot
    from sim.scene import build_scene

    robot = load_robot("op3")
    rest = rest_frame(robot)
    sink = SimSink(build_scene(robot, actor=False), keep_frames=False, mode="pinned")
    clock = RealClock()
    with ModelProcess(None, seed=0) as w:
        w.wait_ready()
        loop = ReactionLoop(FileSource(actor, clock, loop=True), w, RetargetStage(robot), [sink],
                            SafetyFilter(robot.joint_limits, 1 / 30), Watchdog(rest.q), clock, rest,
                            config=__import__("controller.loop").loop.LoopConfig(max_seconds=30))
        killed = []

        def kill_after_commands():
            while loop.commands < 10:
                time.sleep(0.01)
            killed.append(time.perf_counter())
            os.kill(w.pid, signal.SIGKILL)
        threading.Thread(target=kill_after_commands, daemon=True).start()
        rep = loop.run()  # a fault stop: the report says why, no exception
    assert killed and time.perf_counter() - killed[0] < 3.0  # at once, not after a timeout
    assert sink.limp  # torque off, as for an e-stop
    assert rep["stopped_by"].startswith("fault: ModelWorkerError: model worker")
    assert "killed by signal SIGKILL" in rep["stopped_by"] and rep["exit_status"] == 4
    assert [e["kind"] for e in loop.events if e["what"] == "stop"] == ["fault"]
    assert w.proc.exitcode == -signal.SIGKILL


def test_worker_error_comes_back_with_its_message(actor):
    with ModelProcess(None, seed=0) as w:
        w.wait_ready()
        bad = actor[:2].copy()
        bad[1, 3, 0] = np.nan
        w.submit(0, bad)
        with pytest.raises(ModelWorkerError, match=r"failed: \w+Error: actor frames: .*non-finite"):
            for _ in range(500):
                w.wait(0.01)
                w.collect()
        assert not w.proc.is_alive()


def test_hung_worker_is_reported_and_killed(actor):
    with ModelProcess(None, seed=0, answer_timeout=1.0) as w:
        w.wait_ready()
        os.kill(w.pid, signal.SIGSTOP)
        try:
            t0 = time.perf_counter()
            w.submit(0, actor[:4])
            with pytest.raises(ModelWorkerError, match="alive but gave no answer within 1 s"):
                while True:
                    w.wait(0.05)
                    w.collect()
            assert 1.0 <= time.perf_counter() - t0 < 4.0
        finally:
            if w.proc.is_alive():
                os.kill(w.pid, signal.SIGCONT)
        assert not w.proc.is_alive()


def test_a_model_that_cannot_load_is_an_error_at_start(tmp_path):
    w = ModelProcess(str(tmp_path), seed=0)  # no checkpoint there
    with pytest.raises(ModelWorkerError, match="no checkpoint there"):
        w.wait_ready()
    w.close()
    assert not w.proc.is_alive()


def test_worker_exits_when_its_loop_process_is_killed(tmp_path):
    code = ("import os, sys, time\n"
            "from controller.model_process import ModelProcess\n"
            "w = ModelProcess(None)\n"
            "w.wait_ready()\n"
            "print(w.pid, flush=True)\n"
            "time.sleep(60)\n")
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        pid = int(parent.stdout.readline())
        parent.kill()  # no chance to clean up
        parent.wait()
        deadline = time.perf_counter() + 10
        while time.perf_counter() < deadline:
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                break
            if open(f"/proc/{pid}/stat").read().split()[2] == "Z":
                break  # exited; waiting to be reaped by init
            time.sleep(0.05)
        else:
            os.kill(pid, signal.SIGKILL)
            pytest.fail("the model worker outlived its loop process")
    finally:
        if parent.poll() is None:
            parent.kill()


@pytest.mark.parametrize("command", [["run", "--source", "x"], ["demo"], ["bench", "loop"]])
def test_the_commands_default_to_the_worker_and_can_keep_the_model_inline(command, capsys):
    from controller.cli import build_parser

    p = build_parser()
    assert p.parse_args(command).model_process is True
    assert p.parse_args(command + ["--no-model-process"]).model_process is False
    with pytest.raises(SystemExit):
        p.parse_args(command + ["--help"])
    assert "--no-model-process" in capsys.readouterr().out


def test_load_model_takes_sampling_overrides_after_the_path():
    """`--model PATH,steps=5` (reactor run, demo, bench loop): the checkpoint with that
    sampling option; a bad option fails at load naming it."""
    from controller.model_stage import SHIPPED, load_model
    from marrs.model.errors import ConfigError

    model, info = load_model(f"{SHIPPED},steps=5,temperature=0.9")
    assert info.trained and info.path.endswith("nano,steps=5,temperature=0.9")
    assert (model.cfg.sampling.steps, model.cfg.sampling.temperature) == (5, 0.9)
    with pytest.raises(ConfigError, match="'speed=3' is not KEY=VALUE"):
        load_model(f"{SHIPPED},speed=3")
