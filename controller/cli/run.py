"""`reactor run`: the real-time controller on a live stream or a replayed clip.

    reactor run --source udp://127.0.0.1:9000 --robot op3 --sink dynamixel --port /dev/ttyUSB0

Actor frames (UDP: see README "Running the controller" for the frame format; or a clip
file) -> online MARRS -> retargeting -> watchdog -> safety filter -> sinks. The model runs
in a worker process by default (frames in, reactor frames out over a pipe; the loop never
waits on it).

Watch it live with --view [HOST:]PORT (a web page; 127.0.0.1 unless a host is named),
keep a rerun recording with --rrd, and speak ROS 2 with --sink ros2 (JointState and TF
out) or --source ros2:/TOPIC (the actor from TF), without rclpy.

Stopping. E-stop: SIGUSR1, the key 'e' or space (with --keys), or an e-stop packet on the
stream. Ctrl-C (SIGINT) and SIGTERM (a service manager's stop) stop too. A fault stops the
session by itself: the bus fails past its error budget or a servo reports a hardware
error, the model worker dies or stops answering, a thread of the session (stream
receiver, bus, recorder) dies, the recording cannot be written; the free-root simulation
falls (--sim-mode free: its own kind, "fall: ..."). Every one of these holds
the last command, turns torque off on every sink, prints the session report as JSON
(stdout; --report also writes it) with `stopped_by` and `exit_status`, ends the recording
with the same, and exits with the status of its kind:
"""

from __future__ import annotations

import argparse
import sys

from controller.cli import loop_options
from controller.cli.robot_option import ROBOT_HELP


def register(subparsers) -> None:
    from controller.stops import help_text

    p = subparsers.add_parser("run", help="run the real-time reaction controller",
                              description=__doc__ + "\n" + help_text() + "\n", formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--source", required=True,
                   help="udp://HOST:PORT to listen for actor frames (bind 127.0.0.1 unless you name "
                        "another address), ros2:/TOPIC[?prefix=actor/&fps=30] (the actor as ROS 2 TF), "
                        "vmc://HOST:PORT (VMC over OSC, default port 39539), "
                        "bvh://HOST:PORT?skeleton=FILE.bvh (BVH broadcast: connects over TCP, "
                        "&transport=udp listens), camera:N or video:FILE (through the capture "
                        "process; needs `make capture`), or a clip to replay: .h5 (ReGenNet), .npz/.npy [T,56,3|6], "
                        "a recording .jsonl, or a mocap file: .bvh (CMU, Mixamo, Noitom, Xsens; options as "
                        "FILE.bvh?names=cmu&unit=cm&up=z&forward=-y&ground=false) or AMASS .npz")
    p.add_argument("--robot", default="op3", help=f"{ROBOT_HELP} (default: op3)")
    p.add_argument("--sink", default="sim",
                   help="comma-separated sinks: sim (MuJoCo), dynamixel (the servo bus on --port), "
                        "virtual (the real SDK on the virtual servo chain backed by MuJoCo), "
                        "ros2 (JointState and TF topics over DDS) (default: sim)")
    p.add_argument("--port", help="serial port of the servo bus for --sink dynamixel, e.g. /dev/ttyUSB0")
    p.add_argument("--baud", type=int, default=2_000_000, help="bus baud rate (default: 2000000)")
    p.add_argument("--bus-hz", type=float, default=125.0, help="servo bus cycle rate [Hz] (default: 125)")
    p.add_argument("--takeover", action="store_true",
                   help="configure servos even if their torque is already on (a live robot)")
    p.add_argument("--model", metavar="PATH[,KEY=VALUE...]",
                   help="checkpoint folder (default: the shipped marrs/weights/nano); KEY=VALUE overrides a "
                        "sampling option of its config, e.g. marrs/weights/nano,steps=5 (fewer diffusion steps)")
    p.add_argument("--seed", type=int, default=0, help="sampling seed (default: 0)")
    loop_options.add(p, rt_priority=50)
    p.add_argument("--key", action="append", dest="keys",
                   help="HDF5 clip key to replay (repeatable; default: the first clip)")
    p.add_argument("--loop", action="store_true", help="replay the clip in a loop")
    p.add_argument("--fast", action="store_true",
                   help="replays only: virtual time (waits skipped, work at its real speed)")
    p.add_argument("--seconds", type=float, help="stop after this many seconds")
    p.add_argument("--record", help="write the session recording here (.jsonl; incremental)")
    p.add_argument("--video", help="write a video of the simulated robot here (needs a sim sink)")
    p.add_argument("--keys", dest="keyboard", action="store_true",
                   help="read e-stop keys ('e' or space) from the terminal")
    p.add_argument("--max-velocity", type=float, default=4.0, help="joint velocity cap [rad/s] (default: 4)")
    p.add_argument("--max-acceleration", type=float, default=40.0,
                   help="joint acceleration cap [rad/s^2] (default: 40)")
    p.add_argument("--watchdog-ms", type=float, default=200.0,
                   help="stream silence before holding [ms] (default: 200); the last pose is then held 0.3 s and blended to rest over 1 s")
    p.add_argument("--report", help="also write the JSON report to this file")
    loop_options.add_view(p)
    loop_options.add_rrd(p)
    loop_options.add_ros2(p)
    p.set_defaults(func=run)


def session_options(args):
    """The session `reactor run` describes (checked as it is built)."""
    from controller import session_options as so
    from controller.safety import SafetyConfig
    from controller.watchdog import WatchdogConfig

    return so.SessionOptions(
        source=so.SourceOptions(args.source, keys=args.keys, loop=args.loop),
        robot=args.robot,
        model=so.ModelOptions(args.model, seed=args.seed, worker=args.model_process),
        retarget=loop_options.retarget_options(args),
        sinks=so.SinkOptions(loop_options.sink_names(args.sink), sim_mode=args.sim_mode,
                             bus=so.BusOptions(args.port, baud=args.baud, hz=args.bus_hz, takeover=args.takeover)),
        safety=so.SafetyOptions(SafetyConfig(max_velocity=args.max_velocity, max_acceleration=args.max_acceleration),
                                WatchdogConfig(timeout=args.watchdog_ms / 1e3), keyboard=args.keyboard),
        outputs=so.OutputOptions(record=args.record, video=so.VideoOptions(args.video), rrd=args.rrd, view=args.view,
                                 view_linger=args.view_linger),
        run=so.RunOptions(virtual_time=args.fast, max_seconds=args.seconds, rt_priority=args.rt_priority,
                             progress=True),
        ros2=loop_options.ros2_options(args))


def run(args) -> int:
    from controller.cli.report import print_json
    from controller.session import run_session
    from controller.stops import EXIT_STATUS

    report, _ = run_session(session_options(args))
    print_json(report, args.report)
    if report["exit_status"] in (EXIT_STATUS["fault"], EXIT_STATUS["fall"]):
        print(f"reactor run: {report['stopped_by']} (robot stopped, torque off)", file=sys.stderr)
    return report["exit_status"]
