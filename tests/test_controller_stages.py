"""Every source, model stage and sink the session builds has the members the loop uses
(controller/stages.py), and the loop's metrics are their own object."""

import numpy as np
import pytest
from model_util import micro_config, random_model

from controller.clock import RealClock, VirtualClock
from controller.stages import Clock, ModelStage, Observer, Sink, Source

CLIP = "controller/data/demo_actor.h5"


def test_clocks_and_sources_are_what_the_loop_expects():
    from controller.sources import open_source

    assert isinstance(RealClock(), Clock) and isinstance(VirtualClock(), Clock)
    file_source = open_source(CLIP, VirtualClock())
    udp_source = open_source("udp://127.0.0.1:0", RealClock())
    vmc_source = open_source("vmc://127.0.0.1:0", RealClock())
    try:
        for s in (file_source, udp_source, vmc_source):
            assert isinstance(s, Source), type(s).__name__
            assert s.fault is None  # declared, not probed for: the loop reads it every tick
    finally:
        udp_source.close()
        vmc_source.close()


def test_the_ros2_source_sink_and_the_live_view_are_what_the_loop_expects():
    from controller.ros2 import Ros2Options
    from controller.sinks.ros2 import Ros2Sink
    from controller.sinks.view import LiveView
    from controller.sources.ros2 import Ros2Source

    # observers: methods only, so the classes themselves are checked
    assert issubclass(LiveView, Observer) and issubclass(Ros2Sink, Observer)
    dds = Ros2Options(domain=131)  # a domain no other test uses
    source, sink = Ros2Source("/tf", options=dds), Ros2Sink(["a", "b"], dds)
    try:
        assert isinstance(source, Source) and source.fault is None
        assert isinstance(sink, Sink) and sink.measured_q() is None and sink.fault is None
    finally:
        source.close()
        sink.close()


def test_model_stages_are_what_the_loop_expects():
    import torch

    from controller.model_process import ModelProcess
    from controller.model_stage import InProcessModel

    torch.set_num_threads(1)
    assert isinstance(InProcessModel(random_model(micro_config(), dtype=torch.float32), untrained=True),
                      ModelStage)
    for member in ("pending", "in_process", "reset", "submit", "collect", "wait", "stats", "close"):
        assert hasattr(ModelProcess, member), member  # r and lag are set once the worker is ready


def test_sinks_are_what_the_loop_expects():
    from controller.sinks.bus import VirtualRig
    from controller.sinks.sim import SimSink
    from retarget.robots import load_robot
    from sim.scene import build_scene

    robot = load_robot("op3")
    scene = build_scene(robot, actor=False)
    sim = SimSink(scene, mode="pinned")
    assert isinstance(sim, Sink) and sim.measured_q().shape == (len(robot.joint_names),)
    rig = VirtualRig(scene, robot.servos, wire_timing=False)
    try:
        assert isinstance(rig, Sink) and isinstance(rig.sink, Sink)
        assert rig.measured_q() is None  # no fresh read of the servos yet
    finally:
        rig.close()


def test_the_recorder_names_its_fault_like_a_stage(tmp_path):
    from controller.sinks.recorder import Recorder

    rec = Recorder(tmp_path / "r.jsonl", {"robot": "op3"})
    try:
        assert rec.name == f"recorder {tmp_path / 'r.jsonl'}" and rec.fault is None
    finally:
        rec.close()


def test_a_thing_without_the_members_is_not_a_sink():
    class Half:
        name, measured, fault = "half", False, None

        def start(self, q_rest, root_pos, root_quat, now):
            return q_rest

    assert not isinstance(Half(), Sink)


def test_loop_metrics_count_misses_and_keep_the_slowest_tick():
    from controller.loop_metrics import LoopMetrics

    m = LoopMetrics(period=1 / 30, latency_target=0.153)
    m.tick({"model": 0.010}, at=0.0, seconds=0.012, cpu=0.011, work=True)
    m.tick({"sinks": 0.050}, at=1.0, seconds=0.051, cpu=0.002, work=True)  # a miss spent off the CPU
    m.tick({"sinks_idle": 0.001}, at=2.0, seconds=0.060, cpu=0.060, work=False)  # idle: not a miss
    m.command(0.140)
    m.command(0.160)
    m.command(None)
    assert m.deadline_misses == 1 and m.misses_off_cpu == 1 and m.work_ticks == 2
    assert m.commands == 3 and m.late_commands == 1
    lat = m.latency_report()
    assert lat["latency_ms"]["n"] == 2 and lat["latency_ms"]["max"] == pytest.approx(160.0)
    ticks = m.tick_report()
    assert ticks["slowest_tick"]["ms"] == pytest.approx(60.0) and ticks["slowest_tick"]["work"] is False
    assert ticks["missed_ticks"][0]["stages_ms"] == {"sinks": 50.0, "tick": 51.0}
    assert set(m.stages_report()) == {"model", "sinks", "sinks_idle", "tick"}
    assert np.isclose(m.stages_report()["tick"]["max"], 60.0)
