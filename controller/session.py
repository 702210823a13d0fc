"""Assemble a session from options: clock, source, model, retargeting, safety, watchdog,
e-stop, sinks and recorder; run the loop; render the video. The commands `run`, `demo`
and `bench loop` are thin layers over `run_session`.

torch is never imported here: with the model in its worker (the default) the loop's
process does without it; controller.model_stage imports it only where a model runs."""

from __future__ import annotations

import os
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

from controller.bus import DynamixelBus, calibration
from controller.clock import RealClock, VirtualClock
from controller.errors import ControllerError
from controller.estop import EStop
from controller.loop import LoopConfig, ReactionLoop, wall_clock_stamp
from controller.model_process import ModelProcess
from controller.model_stage import InProcessModel, ModelInfo, given_model, load_model
from controller.progress import RunProgress
from controller.realtime import realtime
from controller.retarget_stage import ActorPlacer, RetargetStage, rest_frame
from controller.safety import SafetyFilter
from controller.session_options import SessionOptions
from controller.sinks.bus import BusSink, VirtualRig, bus_caps
from controller.sinks.recorder import Recorder, read_recording
from controller.sinks.rerun import write_rrd
from controller.sinks.ros2 import Ros2Sink
from controller.sinks.sim import SimSink
from controller.sinks.view import LiveView
from controller.sources import FileSource, open_source
from controller.stages import Clock, ModelStage, Observer, Sink, Source
from controller.stops import exit_status
from controller.watchdog import Watchdog
from retarget.robots import load_robot
from sim import render
from sim.scene import build_scene

__all__ = ["SessionOptions", "run_session", "write_session_video"]


def run_session(o: SessionOptions, given: tuple | None = None,
                source: Callable[[Clock], Source] | None = None,
                on_loop: Callable[[ReactionLoop], None] | None = None) -> tuple[dict, object]:
    """Run one session; (report, the sink holding video frames or None). The options were
    checked when they were made (controller/session_options.py). `given`: a (MARRS model,
    trained) built in this process to use instead of `o.model.path`; `source`: opens the
    actor source on the session's clock instead of `o.source` (a benchmark that starts its
    sender once the socket is bound); `on_loop`: called with the ReactionLoop just before
    it runs (the soak injects faults through it)."""
    clock = VirtualClock() if o.run.virtual_time else RealClock()
    estop = EStop()  # from the start: an e-stop while loading latches and stops the loop at once
    estop.install_signal()
    try:
        robot = load_robot(o.robot)
        if {"dynamixel", "virtual"} & set(o.sinks.names) and not robot.servos:
            raise ControllerError(f"robot {robot.name!r} has no servo table; the bus sinks need one "
                                  "(use --robot op3)")
        return _run_with_model(o, _Hooks(given, source, on_loop), clock, robot, estop)
    finally:
        estop.close()


class _Hooks(NamedTuple):
    given: tuple | None
    source: Callable[[Clock], Source] | None
    on_loop: Callable[[ReactionLoop], None] | None


def _run_with_model(o: SessionOptions, hooks: _Hooks, clock, robot, estop: EStop) -> tuple[dict, object]:
    m, prio = o.model, o.run.rt_priority
    if m.worker:
        # started first: it loads the model while this process builds the rest
        reactor = ModelProcess(m.path, seed=m.seed, given=hooks.given, rt_priority=max(prio - 1, 1) if prio else 0)
        try:
            return _run_session(o, hooks, clock, robot, reactor, None, estop)
        finally:
            reactor.close()
    model, info = given_model(*hooks.given) if hooks.given is not None else load_model(m.path, seed=m.seed)
    reactor = InProcessModel(model, seed=m.seed, reanchor=info.trained, untrained=not info.trained)
    return _run_session(o, hooks, clock, robot, reactor, info, estop)


def _run_session(o: SessionOptions, hooks: _Hooks, clock, robot, reactor: ModelStage, info, estop: EStop,
                 ) -> tuple[dict, object]:
    legs = o.retarget.legs
    retarget = RetargetStage(robot, legs=legs)
    rest = rest_frame(robot, legs)
    scale = retarget.root_scale
    skeleton, video = o.source.skeleton, o.outputs.video
    scene = build_scene(robot, actor=True, actor_scale=scale, skeleton=skeleton,
                        width=video.width, height=video.height)
    placer = ActorPlacer(scale, skeleton)
    if info is None:  # the worker's model: ready once loaded
        info = ModelInfo(**reactor.wait_ready())
    tmp_record = None
    if o.outputs.rrd and not o.outputs.record:  # the rerun recording is made from the session's recording
        fd, tmp_record = tempfile.mkstemp(suffix=".jsonl", prefix="reactor-session-")
        os.close(fd)
        o = replace(o, outputs=replace(o.outputs, record=tmp_record))
    try:
        report, video_sink = _run_and_write(o, hooks, clock, robot, reactor, info, estop, retarget, rest, scene,
                                            placer)
    finally:
        if tmp_record is not None:
            Path(tmp_record).unlink(missing_ok=True)
    if tmp_record is not None:
        report.pop("recording", None)
    return report, video_sink


def _run_and_write(o: SessionOptions, hooks: _Hooks, clock, robot, reactor, info, estop: EStop, retarget, rest,
                   scene, placer) -> tuple[dict, object]:
    out, prio = o.outputs, o.run.rt_priority
    views: list[LiveView] = []
    if out.view:  # its process and feeder thread start here, at normal priority
        skeleton = o.source.skeleton
        view = LiveView(out.view, robot.name, retarget.root_scale,
                        None if skeleton is None else skeleton.offsets, linger=out.view_linger)
        views.append(view)
        print(f"reactor: live view at {view.url}", file=sys.stderr, flush=True)
    try:
        with realtime(prio) as rt:  # before the source's and sinks' threads start
            if rt.get("error"):
                print(f"reactor: real-time priority {prio} refused ({rt['error']}); "
                      "running at normal priority", file=sys.stderr)
            report, video_sink = _run_loop(o, hooks, clock, robot, reactor, info, estop, retarget, rest,
                                           scene, placer, views)
    finally:
        # the live view: what it was sent and what it dropped
        observed = [v.close() for v in views]
    if observed:
        report["observers"] = observed
    report["realtime"] = rt
    report["model_stage"] = reactor.close()
    report = {"robot": robot.name, "model": info._asdict(), "sinks_used": list(o.sinks.names), **report}
    if out.record:
        report["recording"] = out.record
    if out.video.path and video_sink is not None and video_sink.frames_qpos:
        v = out.video
        t = time.perf_counter()
        write_session_video(scene, video_sink.frames_qpos, video_sink.frames_actor, v.path,
                            v.width, v.height, every=v.every, fast=v.fast)
        report["video_render_s"] = round(time.perf_counter() - t, 2)
        report["video"] = v.path
    if out.rrd:
        t = time.perf_counter()
        report["rrd"] = write_rrd(read_recording(out.record), out.rrd)
        report["rrd"]["write_s"] = round(time.perf_counter() - t, 2)
    return report, video_sink


def _open_sinks(o: SessionOptions, robot, scene, sinks: list[Sink], observers: list[Observer]):
    """The sinks the options name, appended to `sinks` as each opens (so that the caller
    closes what opened should a later one fail); -> (the sink holding video frames or
    None, the driver this session opened or None)."""
    names, bus_o, caps = o.sinks.names, o.sinks.bus, o.safety.caps
    video_sink, bus = None, None
    if "sim" in names:
        video_sink = SimSink(scene, control_hz=o.sinks.sim_hz, keep_frames=o.outputs.video.path is not None,
                             mode=o.sinks.sim_mode)
        sinks.append(video_sink)
    if "virtual" in names:
        rig = VirtualRig(scene, robot.servos, rate_hz=bus_o.hz, baud=bus_o.baud, safety=caps)
        sinks.append(rig)
        video_sink = video_sink or rig
    if "dynamixel" in names:
        table = robot.servos
        offsets = calibration.load(robot.name)  # measured by `reactor bus calibrate`, if it was
        if offsets is not None:
            table = calibration.apply(table, offsets, str(calibration.calibration_path(robot.name)))
            print(f"reactor: zero offsets from {calibration.calibration_path(robot.name)}", file=sys.stderr)
        bus = DynamixelBus(bus_o.port, bus_o.baud, table, latency_ms=1.0, **bus_caps(caps, bus_o.hz)).open()
        try:
            sinks.append(BusSink(bus, rate_hz=bus_o.hz, takeover=bus_o.takeover))
        except BaseException:
            bus.close()
            raise
    if "ros2" in names:
        ros2 = Ros2Sink(robot.joint_names, o.ros2, skeleton=o.source.skeleton)
        sinks.append(ros2)
        observers.append(ros2)  # it publishes what the loop tells its observers
    return video_sink, bus


def _run_loop(o: SessionOptions, hooks: _Hooks, clock, robot, reactor, info, estop: EStop, retarget, rest,
              scene, placer, views=()) -> tuple[dict, object]:
    """Source, sinks, recorder and the loop, opened and closed around one run."""
    src = o.source
    source = (hooks.source(clock) if hooks.source
              else open_source(src.spec, clock, keys=src.keys, loop=src.loop, ros2=o.ros2))
    if isinstance(source, FileSource) and not src.loop and len(source.actor) <= info.lag:
        source.close()
        raise ControllerError(f"{src.spec}: {len(source.actor)} frame(s); the model answers actor frame k once "
                              f"frame k + {info.lag} has arrived, so no frame of this clip would be answered: a "
                              f"clip needs at least {info.lag + 1} frames (or --loop)")
    sinks: list[Sink] = []
    observers: list[Observer] = list(views)
    video_sink, bus = None, None
    try:
        video_sink, bus = _open_sinks(o, robot, scene, sinks, observers)
        if o.safety.keyboard:
            estop.watch_keys()
        recorder = None
        if o.outputs.record:
            recorder = Recorder(o.outputs.record, {
                "robot": robot.name, "joint_names": list(robot.joint_names), "fps": 30.0, "source": src.spec,
                "model": info.path, "model_trained": info.trained, "sinks": list(o.sinks.names),
                "root_scale": retarget.root_scale, "started": wall_clock_stamp(),
                "virtual_time": o.run.virtual_time})
        progress = None
        if o.run.progress:
            progress = RunProgress(len(source.actor) if isinstance(source, FileSource) and not src.loop else None)
            observers = [*observers, progress]
        loop = ReactionLoop(source, reactor, retarget, sinks,
                            SafetyFilter(robot.joint_limits, 1.0 / 30.0, o.safety.caps),
                            Watchdog(rest.q, o.safety.watchdog), clock, rest, estop=estop,
                            recorder=recorder, placer=placer, observers=observers,
                            config=LoopConfig(max_seconds=o.run.max_seconds))
        if hooks.on_loop is not None:
            hooks.on_loop(loop)
        try:
            report = loop.run()
        finally:
            if progress is not None:
                progress.close()
            if recorder is not None:
                recorder.close({"stopped_by": loop.stopped_by, "exit_status": exit_status(loop.stopped_by),
                                "commands": loop.commands})
    finally:
        source.close()
        if bus is not None:  # the driver this session opened (the virtual rig closes its own)
            bus.close()
    return report, video_sink


def write_session_video(scene, qpos, actor, path, width=640, height=480, fps=30.0, every: int = 1,
                        fast: bool = False) -> str:
    """Frames at the loop rate (30 Hz); `every` n-th of them (the video at fps / n). `fast`:
    a small shadow map and no multisampling (software GL spends most of a frame on them)."""
    qpos = np.asarray(qpos)[::every]
    act = [a for a in actor if a is not None]
    first = act[0] if act else None
    actor = np.array([a if a is not None else first for a in actor])[::every] if first is not None else None
    if fast:
        scene.model.vis.quality.shadowsize = 1024
        scene.model.vis.quality.offsamples = 0
    cam = render.camera_for(render.scene_points(scene, qpos, actor))
    return render.write_video(path, render.frames(scene, qpos, actor, width, height, camera=cam),
                              fps=fps / every)
