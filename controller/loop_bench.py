"""`reactor bench loop`'s measurement: the whole loop on a real-time UDP stream.

A sender process (`reactor send`, normal priority: it stands for another machine) streams
the bundled actor clips in a loop at 30 Hz to the session's UDP source from the moment
that source is bound, for `minutes` of wall-clock time; the session runs as `reactor run`
would. The report adds to the session's figures the CPU time of the controller, the model
worker and the sender, thread counts, and the hardware with its load before and after.
"""

from __future__ import annotations

import dataclasses
import os
import resource
import socket
import subprocess
import sys
import threading
import time

from controller import realtime
from controller.data import DEMO_CLIP, DEMO_KEYS
from controller.model_process import _os_threads
from controller.session import run_session
from controller.session_options import SessionOptions, SourceOptions
from controller.sources import open_source
from marrs.hardware import describe

THREAD_NAMES = ("loop process: main (loop), udp-source, this counter, recorder-fsync if recording, bus-sink "
                "and the virtual chain's pty thread with bus sinks (os_max adds native ones); the model worker "
                "process (default): its main thread and torch's, intra-op threads 1")


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _ThreadCounter:
    """Samples the loop process's Python and OS thread counts once a second."""

    def __init__(self):
        self.threads: list[int] = []
        self.os_threads: list[int] = []
        self._stop = threading.Event()
        threading.Thread(target=self._run, daemon=True).start()

    def _run(self) -> None:
        while not self._stop.wait(1.0):
            self.threads.append(threading.active_count())
            self.os_threads.append(_os_threads() or 0)

    def stop(self) -> None:
        self._stop.set()


def run_loop_bench(options: SessionOptions, minutes: float) -> dict:
    """Stream for `minutes` into a session built from `options` (its source is replaced by
    the UDP stream, its time limit by the stream's length); -> the benchmark's report."""
    port = free_port()
    seconds = minutes * 60.0
    options = dataclasses.replace(options, source=SourceOptions(f"udp://127.0.0.1:{port}"),
                                  run=dataclasses.replace(options.run, max_seconds=seconds + 20.0))
    hw_before = describe()
    cmd = [sys.executable, "-m", "controller.cli", "send", str(DEMO_CLIP), "--to", f"127.0.0.1:{port}",
           "--loop", "--seconds", f"{seconds}", "--end"]
    for k in DEMO_KEYS:
        cmd += ["--key", k]
    sender = None

    def stream_once_bound(clock):
        nonlocal sender
        source = open_source(options.source.spec, clock)
        sender = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, preexec_fn=realtime.leave)
        return source

    counter = _ThreadCounter()
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    t0 = time.perf_counter()
    try:
        report, _ = run_session(options, source=stream_once_bound)
    finally:
        counter.stop()
        if sender is not None:
            sender.wait(timeout=30)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    rc = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    stage = report["model_stage"]
    worker_cpu = stage.get("cpu_s") or 0.0  # the worker's own figure; it is also a child
    children = rc.ru_utime + rc.ru_stime
    return {
        "benchmark": "reactor bench loop",
        "stream": f"UDP 127.0.0.1, binary frames at 30 Hz from a sender process, {minutes} min "
                  "wall clock (real time)",
        "robot": report["robot"], "sinks": report["sinks_used"], "model": report["model"],
        "latency_ms": report["latency_ms"], "latency_target_ms": report["latency_target_ms"],
        "late_commands": report["late_commands"],
        "deadline_ms": report["deadline_ms"], "deadline_misses": report["deadline_misses"],
        "misses_off_cpu": report["misses_off_cpu"], "missed_ticks": report["missed_ticks"],
        "ticks_with_frames": report["ticks_with_frames"], "work_ticks": report["work_ticks"],
        "frames_in": report["frames_in"], "commands": report["commands"],
        "stages_ms": report["stages_ms"], "slowest_tick": report["slowest_tick"],
        "gc_pauses_ms": report["gc_pauses_ms"],
        "gc_frozen": report["gc_frozen"], "source": report["source"],
        "model_stage": stage, "realtime": report["realtime"],
        "cpu": {"controller_s": round(cpu, 2), "controller_cores": round(cpu / wall, 3),
                "model_worker_s": round(worker_cpu, 2), "model_worker_cores": round(worker_cpu / wall, 3),
                "sender_s": round(children - worker_cpu, 2), "wall_s": round(wall, 2)},
        "threads": {"max": max(counter.threads, default=threading.active_count()),
                    "os_max": max(counter.os_threads, default=0),
                    "model_worker_os": stage.get("os_threads"),
                    "torch_threads": stage.get("torch_threads", 1),
                    "names": THREAD_NAMES},
        "hardware": {**hw_before, "load_average_1min_after": round(os.getloadavg()[0], 2)},
        "sink_reports": report["sinks"],
        "view": next(iter(report.get("observers", [])), None),
        "stopped_by": report["stopped_by"],
    }
