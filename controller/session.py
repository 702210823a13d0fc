"""Assemble a session from options: clock, source, model, retargeting, safety, watchdog,
e-stop, sinks and recorder; run the loop; render the video. The commands `run`, `demo`
and `bench loop` are thin layers over `run_session`.

torch is never imported here: with the model in its worker (the default) the loop's
process does without it; controller.model_stage imports it only where a model runs."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from controller.bus import DynamixelBus, calibration
from controller.clock import RealClock, VirtualClock
from controller.errors import ControllerError
from controller.estop import EStop
from controller.loop import LoopConfig, ReactionLoop, wall_clock_stamp
from controller.model_process import ModelProcess
from controller.model_stage import InProcessModel, ModelInfo, given_model, load_model
from controller.realtime import realtime
from controller.retarget_stage import ActorPlacer, RetargetStage, rest_frame
from controller.safety import SafetyConfig, SafetyFilter
from controller.sinks.bus import BusSink, VirtualRig, bus_caps
from controller.sinks.recorder import Recorder
from controller.sinks.sim import SimSink
from controller.sources import FileSource, open_source
from controller.stages import Clock, ModelStage, Sink, Source
from controller.stops import exit_status
from controller.watchdog import Watchdog, WatchdogConfig
from retarget.robots import load_robot
from sim import render
from sim.scene import build_scene

SINKS = ("sim", "dynamixel", "virtual", "ros2")


@dataclass
class SessionOptions:
    source: str
    robot: str = "humanoid"
    sinks: tuple[str, ...] = ("sim",)
    port: str | None = None  # serial port of the real bus
    baud: int = 2_000_000
    bus_hz: float = 125.0
    sim_hz: float = 125.0
    takeover: bool = False
    model: str | None = None  # None: the shipped weights
    seed: int = 0
    fast: bool = False  # virtual time (replays only)
    keys: list[str] | None = None
    loop_clip: bool = False
    max_seconds: float | None = None
    record: str | None = None
    video: str | None = None
    video_every: int = 1  # render every n-th loop frame
    video_fast: bool = False  # small shadow map, no multisampling
    width: int = 640
    height: int = 480
    actor_skeleton: object = None
    keyboard: bool = False
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    watchdog: WatchdogConfig = field(default_factory=WatchdogConfig)
    model_process: bool = True  # the model in a worker process (False: inside the loop's process)
    rt_priority: int = 0  # SCHED_FIFO priority of the loop's threads (the worker's is one less); 0 = off
    ros2: object = None  # controller.ros2.Ros2Options for --sink ros2 and a ros2: source (None: defaults)
    view: str | None = None  # [HOST:]PORT of the live web view (controller/sinks/view.py)
    view_linger: float = 0.0  # keep serving the final state this long after the loop [s]
    rrd: str | None = None  # write a rerun recording here after the loop (controller/sinks/rerun.py)
    on_loop: object = None  # called with the ReactionLoop just before it runs (the soak injects faults)
    progress: bool = False  # a bar of the actor frames answered on stderr (controller/progress.py)


def run_session(o: SessionOptions, given: tuple | None = None,
                source: Callable[[Clock], Source] | None = None) -> tuple[dict, object]:
    """Run one session; (report, the sink holding video frames or None). `given`: a
    (MARRS model, trained) built in this process to use instead of `o.model`; `source`:
    opens the actor source on the session's clock instead of `o.source` (a benchmark
    that starts its sender once the socket is bound)."""
    bad = [s for s in o.sinks if s not in SINKS]
    if bad or not o.sinks:
        raise ControllerError(f"unknown sink(s) {bad}; sinks are: {', '.join(SINKS)}")
    if "dynamixel" in o.sinks and not o.port:
        raise ControllerError("--sink dynamixel needs --port (e.g. /dev/ttyUSB0)")
    if "dynamixel" in o.sinks and o.fast:
        raise ControllerError("a real servo bus runs in real time; drop --fast")
    if "virtual" in o.sinks and o.fast:
        raise ControllerError("the virtual servo chain runs in real time; drop --fast")
    clock = VirtualClock() if o.fast else RealClock()
    estop = EStop()  # from the start: an e-stop while loading latches and stops the loop at once
    estop.install_signal()
    try:
        robot = load_robot(o.robot)
        if {"dynamixel", "virtual"} & set(o.sinks) and not robot.servos:
            raise ControllerError(f"robot {robot.name!r} has no servo table; the bus sinks need one "
                                  "(use --robot op3)")
        return _run_with_model(o, given, source, clock, robot, estop)
    finally:
        estop.close()


def _run_with_model(o: SessionOptions, given, source, clock, robot, estop: EStop) -> tuple[dict, object]:
    if o.model_process:
        # started first: it loads the model while this process builds the rest
        reactor = ModelProcess(o.model, seed=o.seed, given=given,
                               rt_priority=max(o.rt_priority - 1, 1) if o.rt_priority else 0)
        try:
            return _run_session(o, source, clock, robot, reactor, None, estop)
        finally:
            reactor.close()
    model, info = given_model(*given) if given is not None else load_model(o.model, seed=o.seed)
    reactor = InProcessModel(model, seed=o.seed, reanchor=info.trained, untrained=not info.trained)
    return _run_session(o, source, clock, robot, reactor, info, estop)


def _run_session(o: SessionOptions, source, clock, robot, reactor: ModelStage, info, estop: EStop,
                 ) -> tuple[dict, object]:
    retarget = RetargetStage(robot)
    rest = rest_frame(robot)
    scale = retarget.root_scale
    scene = build_scene(robot, actor=True, actor_scale=scale, skeleton=o.actor_skeleton,
                        width=o.width, height=o.height)
    placer = ActorPlacer(scale, o.actor_skeleton)
    if info is None:  # the worker's model: ready once loaded
        info = ModelInfo(**reactor.wait_ready())
    tmp_record = None
    if o.rrd and not o.record:  # the rerun recording is made from the session's recording
        import dataclasses
        import tempfile

        fd, tmp_record = tempfile.mkstemp(suffix=".jsonl", prefix="reactor-session-")
        os.close(fd)
        o = dataclasses.replace(o, record=tmp_record)
    try:
        report, video_sink = _run_and_write(o, source, clock, robot, reactor, info, estop, retarget, rest, scene,
                                            placer)
    finally:
        if tmp_record is not None:
            Path(tmp_record).unlink(missing_ok=True)
    if tmp_record is not None:
        report.pop("recording", None)
    return report, video_sink


def _run_and_write(o: SessionOptions, source, clock, robot, reactor, info, estop: EStop, retarget, rest, scene,
                   placer) -> tuple[dict, object]:
    observers = []
    if o.view:  # its process and feeder thread start here, at normal priority
        from controller.sinks.view import LiveView

        view = LiveView(o.view, robot.name, retarget.root_scale,
                        None if o.actor_skeleton is None else o.actor_skeleton.offsets, linger=o.view_linger)
        observers.append(view)
        print(f"reactor: live view at {view.url}", file=sys.stderr, flush=True)
    try:
        with realtime(o.rt_priority) as rt:  # before the source's and sinks' threads start
            if rt.get("error"):
                print(f"reactor: real-time priority {o.rt_priority} refused ({rt['error']}); "
                      "running at normal priority", file=sys.stderr)
            report, video_sink = _run_loop(o, source, clock, robot, reactor, info, estop, retarget, rest,
                                           scene, placer, observers)
    finally:
        # the live view: what it was sent and what it dropped
        observed = [ob.close() for ob in observers]
    if observed:
        report["observers"] = observed
    report["realtime"] = rt
    report["model_stage"] = reactor.close()
    report = {"robot": robot.name, "model": info._asdict(), "sinks_used": list(o.sinks), **report}
    if o.record:
        report["recording"] = o.record
    if o.video and video_sink is not None and video_sink.frames_qpos:
        t = time.perf_counter()
        write_session_video(scene, video_sink.frames_qpos, video_sink.frames_actor, o.video,
                            o.width, o.height, every=o.video_every, fast=o.video_fast)
        report["video_render_s"] = round(time.perf_counter() - t, 2)
        report["video"] = o.video
    if o.rrd:
        from controller.sinks.recorder import read_recording
        from controller.sinks.rerun import write_rrd

        t = time.perf_counter()
        report["rrd"] = write_rrd(read_recording(o.record), o.rrd)
        report["rrd"]["write_s"] = round(time.perf_counter() - t, 2)
    return report, video_sink


def _run_loop(o: SessionOptions, open_given, clock, robot, reactor, info, estop: EStop, retarget, rest, scene,
              placer, observers=()) -> tuple[dict, object]:
    """Source, sinks, recorder and the loop, opened and closed around one run."""
    source = (open_given(clock) if open_given
              else open_source(o.source, clock, keys=o.keys, loop=o.loop_clip, ros2=o.ros2))
    if isinstance(source, FileSource) and not o.loop_clip and len(source.actor) <= info.lag:
        source.close()
        raise ControllerError(f"{o.source}: {len(source.actor)} frame(s); the model answers actor frame k once "
                              f"frame k + {info.lag} has arrived, so no frame of this clip would be answered: a "
                              f"clip needs at least {info.lag + 1} frames (or --loop)")
    sinks: list[Sink] = []
    video_sink, bus = None, None
    try:
        if "sim" in o.sinks:
            video_sink = SimSink(scene, control_hz=o.sim_hz, keep_frames=o.video is not None)
            sinks.append(video_sink)
        if "virtual" in o.sinks:
            rig = VirtualRig(scene, robot.servos, rate_hz=o.bus_hz, baud=o.baud, safety=o.safety)
            sinks.append(rig)
            video_sink = video_sink or rig
        if "dynamixel" in o.sinks:
            table = robot.servos
            offsets = calibration.load(robot.name)  # measured by `reactor bus calibrate`, if it was
            if offsets is not None:
                table = calibration.apply(table, offsets, str(calibration.calibration_path(robot.name)))
                print(f"reactor: zero offsets from {calibration.calibration_path(robot.name)}", file=sys.stderr)
            bus = DynamixelBus(o.port, o.baud, table, latency_ms=1.0, **bus_caps(o.safety, o.bus_hz)).open()
            sinks.append(BusSink(bus, rate_hz=o.bus_hz, takeover=o.takeover))
        if "ros2" in o.sinks:
            from controller.sinks.ros2 import Ros2Sink

            sinks.append(Ros2Sink(robot.joint_names, o.ros2, skeleton=o.actor_skeleton))
        if o.keyboard:
            estop.watch_keys()
        recorder = None
        if o.record:
            recorder = Recorder(o.record, {"robot": robot.name, "joint_names": list(robot.joint_names),
                                           "fps": 30.0, "source": o.source, "model": info.path,
                                           "model_trained": info.trained, "sinks": list(o.sinks),
                                           "root_scale": retarget.root_scale, "started": wall_clock_stamp(),
                                           "virtual_time": o.fast})
        progress = None
        if o.progress:
            from controller.progress import RunProgress

            progress = RunProgress(len(source.actor) if isinstance(source, FileSource) and not o.loop_clip else None)
            observers = [*observers, progress]
        loop = ReactionLoop(source, reactor, retarget, sinks,
                            SafetyFilter(robot.joint_limits, 1.0 / 30.0, o.safety),
                            Watchdog(rest.q, o.watchdog), clock, rest, estop=estop,
                            recorder=recorder, placer=placer, observers=observers,
                            config=LoopConfig(max_seconds=o.max_seconds))
        if o.on_loop is not None:
            o.on_loop(loop)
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
