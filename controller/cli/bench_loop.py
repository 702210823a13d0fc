"""`reactor bench loop`: the controller's end-to-end latency on a real-time UDP stream.

A sender process streams the bundled actor clip in a loop over UDP (127.0.0.1) at 30 Hz
for --minutes of wall-clock time (no virtual time); the controller runs the full loop
(model, retargeting, watchdog, safety, sink); the model runs in its own worker process
unless --no-model-process. Prints JSON: latency from an actor frame's arrival to the joint
command answering it (p50/p99; model compute included), per-stage timings of the loop's
ticks, the worker's compute per token, deadline misses at 30 Hz (ticks whose work took
longer than 33.3 ms; each missed tick with the loop thread's CPU time in it, and how
many missed while computing less than a period: time off the CPU), CPU use of the controller, the model worker and the sender, thread
counts, hardware and load before and after.
"""

from __future__ import annotations

import argparse
import json
import os

from controller import realtime
from controller.cli import loop_options
from controller.cli.robot_option import ROBOT_HELP


def register(sub) -> None:
    p = sub.add_parser("loop", help="end-to-end latency of the real-time loop on a UDP stream",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--minutes", type=float, default=5.0, help="stream length [min] (default: 5)")
    p.add_argument("--robot", default="op3", help=f"{ROBOT_HELP} (default: op3)")
    p.add_argument("--sink", default="sim", help="sink(s) as for reactor run (default: sim)")
    p.add_argument("--model", help="checkpoint folder (default: the shipped weights)")
    loop_options.add(p, rt_priority=50)
    p.add_argument("--out", help="also write the JSON here")
    loop_options.add_view(p, linger=False)
    loop_options.add_ros2(p)
    p.set_defaults(func=run)


def free_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run(args) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    import resource
    import subprocess
    import sys
    import threading
    import time

    from controller.cli.demo import DEMO_CLIP, DEMO_KEYS
    from controller.session import SessionOptions, dump, run_session
    from marrs.hardware import describe

    port = free_port()
    seconds = args.minutes * 60.0
    hw_before = describe()
    cmd = [sys.executable, "-m", "controller.cli", "send", str(DEMO_CLIP), "--to", f"127.0.0.1:{port}",
           "--loop", "--seconds", f"{seconds}", "--end"]
    for k in DEMO_KEYS:
        cmd += ["--key", k]
    threads = []
    stop = threading.Event()

    from controller.model_process import _os_threads

    os_threads = []

    def count_threads():
        while not stop.wait(1.0):
            threads.append(threading.active_count())
            os_threads.append(_os_threads() or 0)
    threading.Thread(target=count_threads, daemon=True).start()
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    t0 = time.perf_counter()
    opts = SessionOptions(source=f"udp://127.0.0.1:{port}", robot=args.robot,
                          sinks=tuple(args.sink.split(",")), model=args.model,
                          model_process=args.model_process, rt_priority=args.rt_priority,
                          max_seconds=seconds + 20.0, ros2=loop_options.ros2_options(args), view=args.view)
    sender = None

    import controller.sources.udp as udp_mod
    orig_init = udp_mod.UdpSource.__init__

    def init(self, *a, **k):
        nonlocal sender
        orig_init(self, *a, **k)
        # the sender stands for another machine: normal priority, whatever the loop's
        sender = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, preexec_fn=realtime.leave)
    udp_mod.UdpSource.__init__ = init
    try:
        report, _ = run_session(opts)
    finally:
        udp_mod.UdpSource.__init__ = orig_init
        stop.set()
        if sender is not None:
            sender.wait(timeout=30)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    rc = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    stage = report["model_stage"]
    worker_cpu = stage.get("cpu_s") or 0.0  # the worker's own figure; it is also a child
    children = rc.ru_utime + rc.ru_stime
    out = {
        "benchmark": "reactor bench loop",
        "stream": f"UDP 127.0.0.1, binary frames at 30 Hz from a sender process, {args.minutes} min "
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
        "threads": {"max": max(threads, default=threading.active_count()),
                    "os_max": max(os_threads, default=0),
                    "model_worker_os": stage.get("os_threads"),
                    "torch_threads": stage.get("torch_threads", 1),
                    "names": "loop process: main (loop), udp-source, this counter, recorder-fsync if "
                             "recording, bus-sink and the virtual chain's pty thread with bus sinks "
                             "(os_max adds native ones); the model worker process (default): its main "
                             "thread and torch's, intra-op threads 1"},
        "hardware": {**hw_before, "load_average_1min_after": round(os.getloadavg()[0], 2)},
        "sink_reports": report["sinks"],
        "view": next(iter(report.get("observers", [])), None),
        "stopped_by": report["stopped_by"],
    }
    print(json.dumps(out, indent=1, default=float))
    if args.out:
        dump(out, args.out)
    return 0
