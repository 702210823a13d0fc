"""The real-time loop: actor frames in -> online MARRS -> retargeting -> watchdog ->
safety filter -> sinks (and the recorder), with timings per stage.

The loop wakes when actor frames arrive (and at least every frame period, for the
watchdog). Reactor frame k is commanded when actor frame k + r - 1 has arrived: the
earliest a causal model with tokens of r frames can answer every frame (100 ms at 30 fps,
r = 4), plus compute. After a burst only the newest frame's answer is sent (the ones in
between are in the past); the sink's interpolation smooths the step.

The model stage may run in its own process (controller/model_process.py, the default of
the commands): each tick sends the frames that arrived and takes whatever reactor frames
have come back; while an answer is due the loop also wakes for it (in 1 ms slices, real
time even on a virtual clock, since the worker computes in real time), and commands the
newest reactor frame not yet commanded that answers an actor frame at least r - 1 frames
old. In-process, the stage computes inside the tick and the answer is there at once.

Latency of a command = the time from the arrival of the actor frame it answers to the
moment the safe command is handed to the sinks (model compute included, wherever it
runs). A deadline miss = a tick whose work (receive to sinks: every tick that took frames
in or commanded a reactor frame) took longer than one frame period; loop_metrics.py
keeps these figures, this file the control. The stages it drives are typed in stages.py.
"""

from __future__ import annotations

import gc
import sys
import time
import traceback
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from controller.errors import ControllerError
from controller.estop import EStop
from controller.loop_metrics import LoopMetrics
from controller.retarget_stage import RetargetStage
from controller.safety import SafetyFilter
from controller.sinks.recorder import Recorder
from controller.stages import Clock, ModelStage, Observer, Sink, Source
from controller.stops import exit_status
from controller.stops import stopped_by as stop_text
from controller.telemetry import Telemetry, mode_of
from controller.watchdog import Watchdog
from retarget.retargeter import RobotFrame


@dataclass(frozen=True)
class LoopConfig:
    fps: float = 30.0  # motion frame rate [Hz]
    max_seconds: float | None = None  # stop after this much loop time
    latency_target: float | None = None  # [s]; default one token period + 20 ms
    freeze_gc: bool = True  # move everything built before the loop out of the collector's way


class ReactionLoop:
    def __init__(self, source: Source, reactor: ModelStage, retarget: RetargetStage, sinks: list[Sink],
                 safety: SafetyFilter, watchdog: Watchdog, clock: Clock, rest: RobotFrame,
                 estop: EStop | None = None, recorder: Recorder | None = None, placer=None,
                 config: LoopConfig | None = None, observers: Sequence[Observer] = ()):
        self.source, self.reactor, self.retarget = source, reactor, retarget
        self.sinks, self.safety, self.watchdog, self.clock = list(sinks), safety, watchdog, clock
        self.rest = rest
        self.estop = estop or EStop()
        self.recorder, self.placer = recorder, placer
        # the live view, the ROS 2 publisher: told of every command (controller/telemetry.py)
        self.observers = list(observers)
        self._actor_pose = None
        self.config = config or LoopConfig()
        self.period = 1.0 / self.config.fps
        self.delay = reactor.lag  # frames between an actor frame and its answer (the model's)
        self.metrics = LoopMetrics(self.period,
                                   self.config.latency_target or (self.delay + 1) * self.period + 0.020)
        self.events: list[dict] = []
        self._reactor_frames: deque = deque(maxlen=64)  # (actor index, pose)
        self._arrival: dict[int, float] = {}
        self._last_index: int | None = None  # newest actor frame index in
        self._last_cmd = -1  # reactor frame last commanded
        self._segment_start = 0  # answers to frames before it (a worker's, late) are not commanded
        self._root = (np.asarray(rest.root_pos), np.asarray(rest.root_quat))
        self._actor_pos = None
        self.stopped_by: str | None = None

    # -- helpers -----------------------------------------------------------------------------
    def _event(self, what: str, **info) -> None:
        t = self.clock.now()
        self.events.append({"t": round(t - self.t0, 4), "what": what, **info})
        if self.recorder is not None:
            self.recorder.event(t - self.t0, what, **info)
        for o in self.observers:
            o.event(t - self.t0, what, info)

    def _stop_all(self) -> None:
        """Hold and turn torque off on every sink (each tried even if another fails), then
        log the stop: kind and reason are the e-stop latch's first trigger."""
        now = self.clock.now()
        failed = []
        for s in self.sinks:
            try:
                s.torque_off(now)
            except Exception as e:  # noqa: BLE001 - the other sinks still stop
                failed.append(f"{s.name}: {type(e).__name__}: {e}")
        kind, reason = self.estop.kind or "estop", self.estop.reason or "unknown"
        self.stopped_by = stop_text(kind, reason)
        self._event("stop", kind=kind, reason=reason, **({"torque_off_failed": failed} if failed else {}))

    def _fault(self) -> str | None:
        """The first fault a sink, the source or the recorder reports (their threads set it)."""
        parts: list[Sink | Source | Recorder] = [*self.sinks, self.source]
        if self.recorder is not None:
            parts.append(self.recorder)
        for part in parts:
            if part.fault:
                return f"{part.name}: {part.fault}"
        return None

    def _fall(self) -> str | None:
        """The first fall a sink reports (a free-root simulation: `fall`, its cause)."""
        for s in self.sinks:
            if s.fall:
                return f"{s.name}: {s.fall}"
        return None

    # -- the loop ----------------------------------------------------------------------------
    def run(self) -> dict:
        # A full collection scans every object the session built (the scene, the IK, the
        # sinks: ~60k objects, ~25 ms on a shared core), and Python starts one whenever
        # enough survivors pile up, inside whichever tick allocates then. Frozen, they are
        # left out of every collection; the pauses that remain are counted in the report.
        if self.config.freeze_gc:
            gc.collect()
            gc.freeze()
        gc.callbacks.append(self.metrics.gc_callback)
        try:
            return self._run()
        finally:
            gc.callbacks.remove(self.metrics.gc_callback)
            if self.config.freeze_gc:
                gc.unfreeze()

    def _run(self) -> dict:
        clock = self.clock
        self.t0 = clock.now()
        # Sinks that measure a real pose (the servo bus) start first: the commands begin
        # where that robot stands, and simulations are put there too.
        q0 = None
        try:
            for s in sorted(self.sinks, key=lambda s: not s.measured):
                q = s.start(self.rest.q if q0 is None else q0, self.rest.root_pos, self.rest.root_quat, self.t0)
                q0 = q if q0 is None else q0
        except BaseException:  # a sink that cannot start (a servo missing): the others are closed, torque off
            for s in self.sinks:
                self._close(s)
            raise
        self.safety.reset(self.rest.q if q0 is None else q0, self.t0)
        self._event("start", sinks=[s.name for s in self.sinks])
        next_wake = self.t0 + self.period
        wd_seen = len(self.watchdog.events)
        try:
            while True:
                if self.config.max_seconds is not None and clock.now() - self.t0 >= self.config.max_seconds:
                    self.stopped_by = "time limit"
                    break
                if self.source.estop_requested:
                    self.estop.trigger("stream command")
                fault = self._fault()
                if fault:
                    self.estop.fault(fault)
                fall = self._fall()
                if fall:
                    self.estop.trigger(fall, "fall")
                if self.estop.active:
                    self._stop_all()
                    break
                frames = self._wait(next_wake)
                if not frames and self.source.ended and not self.reactor.pending:
                    self.stopped_by = "end of stream"
                    break
                self._tick(frames)
                next_wake = clock.now() + self.period
                for _, state in self.watchdog.events[wd_seen:]:
                    self._event(f"watchdog:{state}")
                wd_seen = len(self.watchdog.events)
        except Exception as e:  # noqa: BLE001 - the model worker died, a stage failed: stop safely, say so
            if not isinstance(e, ControllerError):
                traceback.print_exc(file=sys.stderr)  # a bug: its traceback, after the safe stop below
            self.estop.fault(f"{type(e).__name__}: {e}".splitlines()[0])
            self._stop_all()
        finally:
            metrics = [self._close(s) for s in self.sinks]
            for o in self.observers:  # (the recorder has it in its end record)
                o.event(clock.now() - self.t0, "stopped", {"reason": self.stopped_by or "error"})
        return self.report(metrics)

    @staticmethod
    def _close(sink) -> dict:
        try:
            return sink.close()
        except Exception as e:  # noqa: BLE001
            return {"sink": sink.name, "fault": f"close failed: {type(e).__name__}: {e}"}

    def _wait(self, next_wake: float) -> list:
        """Actor frames, waiting until `next_wake` at most; returns early, possibly with no
        frames, when reactor frames come back from a model worker."""
        if not self.reactor.pending:
            return self.source.poll(max(0.0, next_wake - self.clock.now()))
        while True:  # an answer is due: watch for it and for frames, in real time
            frames = self.source.poll(0.0)
            if frames or self.reactor.wait(0.0):
                return frames
            left = next_wake - self.clock.now()
            if left <= 0 or not self.reactor.pending:
                return self.source.poll(max(0.0, left))
            if self.reactor.wait(min(left, 0.001)):
                return self.source.poll(0.0)

    def _tick(self, frames) -> None:
        clock, tm = self.clock, {}
        t_start, c_start = clock.now(), time.thread_time()
        cmd_index, frame, pose = None, None, None
        if frames:
            tm["receive"] = t_start - frames[-1].arrival
            if any(f.new_segment for f in frames):
                first = next(f for f in frames if f.new_segment)
                frames = [f for f in frames if f.index >= first.index]
                self.reactor.reset(first.index)
                self._segment_start = first.index
                self.retarget.reset()
                self._reactor_frames.clear()
                self.metrics.segments += 1
                self._event("new_segment", at_frame=first.index)
            for f in frames:
                self._arrival[f.index] = f.arrival
                if self.recorder is not None:
                    self.recorder.actor(f.arrival - self.t0, f)
            self.metrics.frames(len(frames))
            self.watchdog.frame_arrived(t_start)
            t = clock.now()
            self.reactor.submit(frames[0].index, np.stack([f.pose for f in frames]))
            tm["model"] = clock.now() - t
            self._last_index = frames[-1].index
            self._actor_pose = frames[-1].pose
            if self.placer is not None:
                self._actor_pos = self.placer(frames[-1].pose)
        t = clock.now()
        out = self.reactor.collect()
        if frames or out:
            tm["model"] = tm.get("model", 0.0) + clock.now() - t
        self._reactor_frames.extend(out)
        self.metrics.reactor_frames += len(out)
        if self.recorder is not None:
            for k, pose in out:
                self.recorder.reactor(self._arrival.get(k, t) - self.t0, k, pose)
        if (frames or out) and self._last_index is not None:
            # the newest reactor frame not yet commanded whose actor frame is in (r - 1 frames
            # ago for a same-time model, now for an anticipating one)
            want = self._last_index - self.delay
            first = max(self._last_cmd + 1, self._segment_start)
            k, pose = next(((k, p) for k, p in reversed(self._reactor_frames) if first <= k <= want),
                           (None, None))
            if pose is not None:
                self.metrics.superseded += sum(first <= j < k for j, _ in self._reactor_frames)
                self._last_cmd = k
                t = clock.now()
                frame = self.retarget(pose)
                tm["retarget"] = clock.now() - t
                if frame is not None:
                    cmd_index = k
                    self._root = (frame.root_pos, frame.root_quat)
                else:
                    self._event("retarget_failed", frame=k, error=self.retarget.last_error)
        if frames:  # arrivals still needed: those not older than the last command (bounded)
            cut = max(min(self._last_cmd, frames[-1].index - 4 * self.reactor.r),
                      frames[-1].index - 256)
            for k in [k for k in self._arrival if k < cut]:
                del self._arrival[k]
        now = clock.now()
        target = self.watchdog(now, frame.q if frame is not None else None)
        work = bool(frames or out)
        if target is None:
            if self.sinks:  # nothing new to send: simulated sinks still keep up with the clock
                t = clock.now()
                for s in self.sinks:
                    s.idle(t)
                tm["sinks_idle"] = clock.now() - t
            self._account(tm, t_start, c_start, work)
            return
        t = clock.now()
        q = self.safety(target, t)  # the caps hold over the loop clock's time, however ticks fall
        t_cmd = clock.now()
        tm["safety"] = t_cmd - t
        latency = None
        if cmd_index is not None and cmd_index in self._arrival:
            latency = t_cmd - self._arrival[cmd_index]
        for s in self.sinks:
            s.command(t_cmd, q, self._root[0], self._root[1], self._actor_pos)
        tm["sinks"] = clock.now() - t_cmd
        self.metrics.command(latency)
        if self.recorder is not None:
            t = clock.now()
            self.recorder.command(t_cmd - self.t0, cmd_index, q,
                                  np.concatenate([self._root[0], self._root[1]]),
                                  None if latency is None else round(latency, 6),
                                  {k: round(v * 1e3, 3) for k, v in tm.items()}, self.watchdog.state,
                                  dict(self.safety.counts))
            tm["record"] = clock.now() - t
        if self.observers:
            t = clock.now()
            self._observe(t_cmd, cmd_index, q, latency, tm, pose if cmd_index is not None else None)
            tm["observe"] = clock.now() - t
        self._account(tm, t_start, c_start, work)

    def _observe(self, t_cmd: float, index, q, latency, tm: dict, reactor_pose) -> None:
        # the first sink's that measures (the simulation's before the servos': sinks in SINKS order)
        measured = next((m for m in (s.measured_q() for s in self.sinks) if m is not None), None)
        rec = Telemetry(t=t_cmd - self.t0, index=index, q=q, measured=measured,
                        root=np.concatenate([self._root[0], self._root[1]]), actor=self._actor_pos,
                        actor_pose=self._actor_pose, reactor_pose=reactor_pose, latency=latency,
                        stages=dict(tm), clamps=dict(self.safety.counts), watchdog=self.watchdog.state,
                        mode=mode_of(self.watchdog.state, self.estop.active), commands=self.commands,
                        deadline_misses=self.metrics.deadline_misses)
        for o in self.observers:
            o.observe(rec)

    def _account(self, tm: dict, t_start: float, c_start: float, work: bool) -> None:
        if not work and not tm:
            return
        seconds = self.clock.now() - t_start
        cpu = time.thread_time() - c_start  # the loop thread's CPU time in the tick
        self.metrics.tick(tm, t_start - self.t0, seconds, cpu, work)

    @property
    def commands(self) -> int:
        return self.metrics.commands

    # -- summary -----------------------------------------------------------------------------
    def report(self, sink_metrics: list[dict]) -> dict:
        m = self.metrics
        return {
            "stopped_by": self.stopped_by,
            "exit_status": exit_status(self.stopped_by),
            "seconds": round(self.clock.now() - self.t0, 3),
            "virtual_time": bool(self.clock.virtual),
            "frames_in": m.frames_in,
            "commands": m.commands,
            "reactor_frames": m.reactor_frames,
            "superseded": m.superseded,
            **m.latency_report(),
            "model_stage": self.reactor.stats(),
            **m.tick_report(),
            "gc_frozen": self.config.freeze_gc,
            "stages_ms": m.stages_report(),
            "source": self.source.stats(),
            "safety": dict(self.safety.counts),
            "retarget_failures": self.retarget.failures,
            "segments": m.segments,
            "events": self.events[:200],
            "sinks": sink_metrics,
        }


def wall_clock_stamp() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S")
