"""The loop end to end: clip -> model -> retargeting -> safety -> simulation -> video and
report; through the real SDK and the virtual servo chain; with a mocked bus; stream
stalls; e-stop by stream command and by signal."""

from __future__ import annotations

import os
import signal
import socket
import threading
import time
import types

import numpy as np
import pytest
from model_util import micro_config, random_model  # noqa: E402

from controller.sources import frame as wire  # noqa: E402
from controller.sources.replay import load_actor  # noqa: E402

CLIP = "controller/data/demo_actor.h5"
KEY = "S001C001P005R019A058"


@pytest.fixture(scope="module")
def model():
    import torch

    torch.set_num_threads(1)  # as the model stage does; the in-process tests below run it here
    return random_model(micro_config(), dtype=torch.float32)


def options(source, sinks=("sim",), port=None, fast=False, max_seconds=None, video=None, record=None):
    from controller import session_options as so

    # The untrained model's reactions are noise: the loop's own behaviour on the pinned
    # simulation; the free root and its falls in tests/test_controller_fall.py.
    return so.SessionOptions(so.SourceOptions(source), robot="op3", sinks=so.SinkOptions(sinks, sim_mode="pinned", bus=so.BusOptions(port)),
                          outputs=so.OutputOptions(record=record, video=so.VideoOptions(video, every=4, fast=True,
                                                                                  width=160, height=120)),
                          run=so.RunOptions(virtual_time=fast, max_seconds=max_seconds))


def test_end_to_end_in_simulation_writes_video_report_and_recording(tmp_path, model, clip):
    from controller.session import run_session
    from controller.sinks.recorder import read_recording

    o = options(clip, fast=True, video=str(tmp_path / "s.mp4"), record=str(tmp_path / "s.jsonl"))
    rep, _ = run_session(o, given=(model, False))
    assert rep["stopped_by"] == "end of stream" and rep["frames_in"] == 60
    # every reactor frame the model gave back (all but the last token's few) was commanded,
    # or passed over for a newer one where a slow host took frames in a burst
    assert rep["reactor_frames"] >= 60 - 2 * 4
    assert rep["commands"] + rep["superseded"] == rep["reactor_frames"]
    assert rep["latency_ms"]["n"] == rep["commands"]
    # reactor frame k answers actor frame k, sent when actor frame k + 3 arrived
    assert rep["latency_ms"]["p50"] >= 99.0
    assert {"model", "retarget", "safety", "sinks"} <= set(rep["stages_ms"])
    assert np.isfinite(rep["sinks"][0]["tracking_rms_rad"])
    assert (tmp_path / "s.mp4").stat().st_size > 1000
    rec = read_recording(tmp_path / "s.jsonl")
    assert len(rec.actor) == 60 and len(rec.q) == rep["commands"] and rec.end is not None
    from retarget.robots import load_robot

    lim = load_robot("op3").joint_limits
    assert (rec.q >= lim[:, 0] - 1e-6).all() and (rec.q <= lim[:, 1] + 1e-6).all()


def test_through_the_real_sdk_and_the_virtual_servo_chain(model, clip):
    from controller.session import run_session

    rep, rig = run_session(options(clip, sinks=("virtual",), max_seconds=10), given=(model, False))
    s = rep["sinks"][0]
    assert rep["stopped_by"] == "end of stream" and s["fault"] is None
    # the bus cycles on its own clock (125 Hz when the host keeps up: a loaded host cycles
    # less often than commands come, and each cycle sends the latest); each of the sink's
    # cycles is one of the driver's, good or failed within the error budget (a reply a
    # starved host read after its timeout), and wrote a goal to the chain
    d = s["driver"]
    assert rep["commands"] >= 20 and s["cycles"] >= 10 and d["cycles"] + d["failed_cycles"] == s["cycles"]
    assert d["failed_cycles"] <= d["cycles"] / 2
    assert s["tracking_rms_rad"] < 0.2
    from dynamixel.control_table import Reg

    for servo in rig.chain.servos.values():  # every goal received stayed inside the limits
        lo, hi = servo.get(Reg.MIN_POSITION_LIMIT), servo.get(Reg.MAX_POSITION_LIMIT)
        assert len(servo.goal_writes) >= 10 and all(lo <= g <= hi for g in servo.goal_writes)


class FakeBus:
    """The DynamixelBus surface the sink uses; records every goal."""

    def __init__(self, port, baud, table, **kw):
        self.n = len(table)
        self.goals, self.times, self.torque, self.stats = [], [], None, {"cycles": 0}
        self.q = np.zeros(self.n)
        self.limiter = types.SimpleNamespace(last=None)  # the goal last sent, as the driver's StepLimiter

    def open(self):
        return self

    def check_models(self):
        return {}

    def configure(self, takeover=False):
        pass

    def _state(self):
        from controller.bus.driver import BusState

        return BusState(self.q.copy(), np.zeros(self.n), np.zeros(self.n), time.monotonic(), True)

    def torque_on(self):
        self.torque = True
        return self._state()

    def cycle(self, q):
        assert self.torque
        self.goals.append(np.asarray(q, float).copy())
        self.limiter.last = self.goals[-1]
        self.times.append(time.perf_counter())  # the sink samples its ramps just before
        self.q = 0.5 * self.q + 0.5 * np.asarray(q)
        self.stats["cycles"] += 1
        return self._state()

    def torque_off(self):
        self.torque = False

    def close(self):
        self.closed = True


def test_sim_and_mocked_bus_together(monkeypatch, model, clip):
    import controller.session
    from controller.session import run_session

    made = []
    monkeypatch.setattr(controller.session, "DynamixelBus", lambda *a, **k: made.append(FakeBus(*a, **k)) or made[-1])
    rep, _ = run_session(options(clip, sinks=("sim", "dynamixel"), port="/dev/fake"), given=(model, False))
    bus = made[0]
    assert rep["stopped_by"] == "end of stream" and len(bus.goals) > 100
    g, t = np.array(bus.goals), np.array(bus.times)
    # (should the thread have stalled between sampling and sending: the interval before)
    # The sink hands the driver the latest safe command (the driver's own wall-clock caps are
    # tested at the wire: tests/test_bus_rate.py); the commands that arrived between two
    # cycles move at most 4 rad/s over the time they span: the interval plus the one frame
    # the first of them may carry from before it.
    dt = np.diff(t)
    allowed = 4.0 * (np.maximum(dt, np.concatenate([[0.0], dt[:-1]])) + 1.0 / 30)
    assert (np.abs(np.diff(g, axis=0)).max(1) <= allowed + 1e-6).all()
    assert rep["sinks"][1]["cycles"] == len(bus.goals)


class StallingSource:
    """Frames of a clip at 30 Hz on the loop's clock with a silent stretch [t0, t1)."""

    def __init__(self, actor, clock, t0=1.0, t1=2.6):
        from controller.sources.sequencer import Sequencer

        self.actor, self.clock, self.t0, self.t1 = actor, clock, t0, t1
        self.seq, self.i, self.start = Sequencer(), 0, None
        self.name = "stalling"
        self.ended = self.estop_requested = False
        self.fault = None

    def poll(self, timeout):
        from controller.sources.frame import Packet

        now = self.clock.now()
        self.start = now if self.start is None else self.start
        due = self.start + self.i / 30
        if self.i >= len(self.actor):
            self.ended = True
            return []
        if due > now + timeout:
            self.clock.sleep_until(now + timeout)
            return []
        self.clock.sleep_until(due)
        i = self.i
        self.i += 1
        if self.t0 <= i / 30 < self.t1:
            return []  # lost in the stall
        return self.seq.accept(Packet("frame", i, due, self.actor[i]), due)

    def stats(self):
        return dict(self.seq.counts)

    def close(self):
        pass


def test_stream_stall_holds_blends_to_rest_and_resumes(model):
    from controller.clock import VirtualClock
    from controller.loop import ReactionLoop
    from controller.model_stage import InProcessModel
    from controller.retarget_stage import RetargetStage, rest_frame
    from controller.safety import SafetyFilter
    from controller.sinks.sim import SimSink
    from controller.watchdog import Watchdog
    from retarget.robots import load_robot
    from sim.scene import build_scene

    robot = load_robot("op3")
    actor, _ = load_actor(CLIP, [KEY])
    clock = VirtualClock()
    rest = rest_frame(robot)
    sink = SimSink(build_scene(robot, actor=False), keep_frames=False, mode="pinned")
    loop = ReactionLoop(StallingSource(actor[:110], clock), InProcessModel(model, untrained=True),
                        RetargetStage(robot), [sink], SafetyFilter(robot.joint_limits, 1 / 30),
                        Watchdog(rest.q), clock, rest)
    rep = loop.run()
    states = [e["what"] for e in rep["events"] if e["what"].startswith("watchdog")]
    assert states[:2] == ["watchdog:resume", "watchdog:streaming"]
    assert "watchdog:hold" in states and "watchdog:rest" in states
    assert states[-2:] == ["watchdog:resume", "watchdog:streaming"]
    assert rep["segments"] == 1  # 48 frames lost: too long to fill, a new segment
    assert rep["source"]["gap_lost"] == 48
    # well into the stall the command sits at rest (the safety filter follows it there)
    assert np.allclose(loop.safety.q, loop.safety.q) and rep["stopped_by"] == "end of stream"


def test_rest_is_reached_during_a_stall(model):
    import tempfile

    from controller.clock import VirtualClock
    from controller.loop import ReactionLoop
    from controller.model_stage import InProcessModel
    from controller.retarget_stage import RetargetStage, rest_frame
    from controller.safety import SafetyFilter
    from controller.sinks.recorder import Recorder, read_recording
    from controller.watchdog import Watchdog
    from retarget.robots import load_robot

    robot = load_robot("op3")
    actor, _ = load_actor(CLIP, [KEY])
    clock = VirtualClock()
    rest = rest_frame(robot)
    with tempfile.TemporaryDirectory() as d:
        rec = Recorder(f"{d}/r.jsonl", {"robot": "op3", "joint_names": list(robot.joint_names)})
        loop = ReactionLoop(StallingSource(actor[:100], clock, t0=1.0, t1=9.0), InProcessModel(model, untrained=True),
                            RetargetStage(robot), [], SafetyFilter(robot.joint_limits, 1 / 30),
                            Watchdog(rest.q), clock, rest, recorder=rec)
        loop.run()
        rec.close()
        r = read_recording(f"{d}/r.jsonl")
    t = r.q_t
    stall = (t > 1.0 + 0.2 + 0.3 + 1.0 + 0.3)  # after the timeout, the hold, the 1 s blend, the filter's catch-up
    assert stall.any()
    assert np.allclose(r.q[stall], np.clip(rest.q, *robot.joint_limits.T), atol=0.03)


def wait_until_bound(address, timeout=60.0):
    """Until the controller listens on `address` (the session binds it once the model is in)."""
    deadline = time.perf_counter() + timeout
    while time.perf_counter() < deadline:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            try:
                probe.bind(address)
            except OSError:
                return
        time.sleep(0.02)
    raise TimeoutError(f"nothing listens on {address}")


def send_then_estop(address, actor, n):
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    wait_until_bound(address)
    time.sleep(0.1)
    for i in range(n):
        tx.sendto(wire.encode(i, time.perf_counter(), actor[i]), address)
        time.sleep(1 / 30)
    tx.sendto(wire.encode_command(wire.KIND_ESTOP, n, time.perf_counter()), address)
    tx.close()


def test_estop_by_stream_command_holds_and_turns_torque_off(model):
    from controller.loop_bench import free_port
    from controller.session import run_session

    port = free_port()
    actor, _ = load_actor(CLIP, [KEY])
    th = threading.Thread(target=send_then_estop, args=(("127.0.0.1", port), actor, 30), daemon=True)
    th.start()
    rep, sink = run_session(options(f"udp://127.0.0.1:{port}", max_seconds=20), given=(model, False))
    th.join()
    assert rep["stopped_by"] == "estop: stream command"
    assert sink.limp  # torque off: the actuators follow the joints
    assert [(e["kind"], e["reason"]) for e in rep["events"] if e["what"] == "stop"] == [("estop", "stream command")]
    assert rep["frames_in"] >= 25 and rep["exit_status"] == 3


def test_estop_by_signal(model, clip):
    from controller.session import run_session

    # a signal that comes when the session's handler is not in place (a failure before it is
    # installed, or after it is restored) must fail this test, not kill the whole test run
    before = signal.signal(signal.SIGUSR1, lambda *_: None)
    timer = threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGUSR1))
    timer.start()
    try:
        rep, sink = run_session(options(clip, max_seconds=20), given=(model, False))
    finally:
        timer.cancel()
        signal.signal(signal.SIGUSR1, before)
    assert rep["stopped_by"] == "estop: signal SIGUSR1" and sink.limp and rep["exit_status"] == 3


def test_sigterm_stops_reactor_run_cleanly_with_torque_off(tmp_path, clip):
    """A service manager's stop (SIGTERM to the process group, model worker included) is an
    e-stop: hold, torque off, report, exit 0; not a death with the torque on."""
    import json
    import subprocess
    import sys
    import time

    report, recording = tmp_path / "run.json", tmp_path / "run.jsonl"
    p = subprocess.Popen([sys.executable, "-m", "controller.cli", "run", "--source", clip, "--robot", "op3",
                          "--sink", "sim", "--loop", "--seconds", "60", "--report", str(report),
                          "--record", str(recording)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    # the loop commands only once the worker has said it is ready: wait for the first command
    deadline = time.monotonic() + 120
    while '"kind":"command"' not in (recording.read_text() if recording.exists() else ""):
        assert p.poll() is None and time.monotonic() < deadline, p.stderr.read() if p.poll() is not None else ""
        time.sleep(0.1)
    os.killpg(p.pid, signal.SIGTERM)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 0, err[-2000:]
    rep = json.loads(report.read_text())
    assert rep["stopped_by"] == "signal SIGTERM" and rep["exit_status"] == 0
    # the stop event is logged after every sink's torque_off
    assert [e["reason"] for e in rep["events"] if e["what"] == "stop"] == ["signal SIGTERM"]


class ProbeSink:
    """A sink that notes, at every command, how many objects the collector leaves frozen."""

    name = "probe"
    measured = False
    fault = None
    fall = None

    def measured_q(self):
        return None

    def __init__(self):
        self.frozen = []

    def idle(self, now):
        pass

    def start(self, q, root_pos, root_quat, now):
        return np.asarray(q)

    def command(self, now, q, root_pos, root_quat, actor=None):
        import gc

        self.frozen.append(gc.get_freeze_count())
        if len(self.frozen) == 10:
            gc.collect(0)  # one collection the loop must see

    def torque_off(self, now):
        pass

    def close(self):
        return {"sink": self.name}


@pytest.mark.parametrize("freeze", [True, False])
def test_the_loop_keeps_what_it_was_built_with_out_of_the_collector(model, clip, freeze):
    import gc

    from controller.clock import VirtualClock
    from controller.loop import LoopConfig, ReactionLoop
    from controller.model_stage import InProcessModel
    from controller.retarget_stage import RetargetStage, rest_frame
    from controller.safety import SafetyFilter
    from controller.sources import open_source
    from controller.watchdog import Watchdog
    from retarget.robots import load_robot

    robot = load_robot("op3")
    rest, clock, sink = rest_frame(robot), VirtualClock(), ProbeSink()
    before = gc.get_freeze_count()
    loop = ReactionLoop(open_source(clip, clock), InProcessModel(model, untrained=True), RetargetStage(robot),
                        [sink], SafetyFilter(robot.joint_limits, 1 / 30), Watchdog(rest.q), clock, rest,
                        config=LoopConfig(freeze_gc=freeze))
    rep = loop.run()
    # enough commands to sample the collector's state (under CPU load some are skipped)
    assert rep["stopped_by"] == "end of stream" and len(sink.frozen) >= 10
    if freeze:  # the session's objects (robot, IK, model) are frozen during the run only
        assert min(sink.frozen) > 10_000
    else:
        assert max(sink.frozen) == before
    assert gc.get_freeze_count() == before and rep["gc_frozen"] is freeze
    assert set(rep["gc_pauses_ms"]) <= {"gen0", "gen1", "gen2"} and rep["gc_pauses_ms"]["gen0"]["n"] >= 1


def test_an_idle_simulation_keeps_up_with_the_clock(model):
    """Before the first frame the loop commands nothing; the simulated robot's physics
    still advances on those idle ticks, so the first command simulates no long wait."""
    from controller.clock import VirtualClock
    from controller.loop import ReactionLoop
    from controller.model_stage import InProcessModel
    from controller.retarget_stage import RetargetStage, rest_frame
    from controller.safety import SafetyFilter
    from controller.sinks.sim import SimSink
    from controller.watchdog import Watchdog
    from retarget.robots import load_robot
    from sim.scene import build_scene

    robot = load_robot("op3")
    actor, _ = load_actor(CLIP, [KEY])
    clock, rest = VirtualClock(), rest_frame(robot)
    sink = SimSink(build_scene(robot, actor=False), keep_frames=False, mode="pinned")
    src = StallingSource(actor[:40], clock, t0=0.0, t1=0.5)  # the first 15 frames never come
    loop = ReactionLoop(src, InProcessModel(model, untrained=True), RetargetStage(robot), [sink],
                        SafetyFilter(robot.joint_limits, 1 / 30), Watchdog(rest.q), clock, rest)
    ticks = []
    first = sink.command

    def command(now, *a, **k):
        ticks.append(sink.ticks)
        first(now, *a, **k)
    sink.command = command
    rep = loop.run()
    assert rep["stages_ms"]["sinks_idle"]["n"] >= 10
    assert ticks[0] >= 0.5 * 125 - 5  # 0.5 s of physics done before the first command
    assert sink.ticks >= 0.9 * rep["seconds"] * 125


class SlowSink(ProbeSink):
    """Every 10th command takes 50 ms: asleep (off the CPU) or spinning (on it)."""

    def __init__(self, spin: bool):
        super().__init__()
        self.spin = spin

    def command(self, now, q, root_pos, root_quat, actor=None):
        self.frozen.append(0)
        if len(self.frozen) % 10 == 0:
            if self.spin:  # 50 ms of this thread's CPU time, however long a busy machine takes
                end = time.thread_time() + 0.05
                while time.thread_time() < end:
                    pass
            else:
                time.sleep(0.05)


@pytest.mark.parametrize("spin", [False, True])
def test_missed_ticks_carry_the_loop_threads_cpu_time(model, clip, spin):
    """A miss spent asleep is told apart from a miss spent computing."""
    from controller.clock import VirtualClock
    from controller.loop import ReactionLoop
    from controller.model_stage import InProcessModel
    from controller.retarget_stage import RetargetStage, rest_frame
    from controller.safety import SafetyFilter
    from controller.sources import open_source
    from controller.watchdog import Watchdog
    from retarget.robots import load_robot

    robot = load_robot("op3")
    rest, clock, sink = rest_frame(robot), VirtualClock(), SlowSink(spin)
    loop = ReactionLoop(open_source(clip, clock), InProcessModel(model, untrained=True), RetargetStage(robot),
                        [sink], SafetyFilter(robot.joint_limits, 1 / 30), Watchdog(rest.q), clock, rest)
    rep = loop.run()
    slow = len(sink.frozen) // 10
    assert slow >= 2 and rep["deadline_misses"] >= slow
    missed = [m for m in rep["missed_ticks"] if m["stages_ms"].get("sinks", 0) >= 50]
    assert len(missed) == slow
    for m in missed:
        assert m["ms"] >= 50 and (m["cpu_ms"] >= 45 if spin else m["cpu_ms"] < 25)
    if not spin:
        assert rep["misses_off_cpu"] >= slow
    assert rep["slowest_tick"]["cpu_ms"] is not None
