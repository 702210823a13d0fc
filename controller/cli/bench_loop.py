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

from controller.cli import loop_options
from controller.cli.robot_option import ROBOT_HELP


def register(sub) -> None:
    p = sub.add_parser("loop", help="end-to-end latency of the real-time loop on a UDP stream",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--minutes", type=float, default=5.0, help="stream length [min] (default: 5)")
    p.add_argument("--robot", default="op3", help=f"{ROBOT_HELP} (default: op3)")
    p.add_argument("--sink", default="sim", help="sink(s) as for reactor run (default: sim)")
    p.add_argument("--model", metavar="PATH[,KEY=VALUE...]",
                   help="checkpoint folder (default: the shipped weights); KEY=VALUE overrides a sampling option")
    loop_options.add(p, rt_priority=50)
    p.add_argument("--out", help="also write the JSON here")
    loop_options.add_view(p, linger=False)
    loop_options.add_ros2(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from controller import session_options as so
    from controller.cli.report import print_json
    from controller.loop_bench import run_loop_bench

    opts = so.SessionOptions(source=so.SourceOptions("udp://"), robot=args.robot,
                             model=so.ModelOptions(args.model, worker=args.model_process),
                             retarget=loop_options.retarget_options(args),
                             sinks=so.SinkOptions(loop_options.sink_names(args.sink), sim_mode=args.sim_mode),
                             outputs=so.OutputOptions(view=args.view), run=so.RunOptions(rt_priority=args.rt_priority),
                             ros2=loop_options.ros2_options(args))
    print_json(run_loop_bench(opts, args.minutes), args.out)
    return 0
